"""Rig any UsdSkel body: the sample's anatomical template transferred to another skeleton and skin.

``usdarm rig`` (writer.rig_file) in five steps, read -> fit -> check -> write:

1. **Roles -> joints** (roles): a joint map (joint_map) or a guess from common naming conventions.
2. **Landmark frames** (template.Frames, target.build_target): bone and body frames and the skin's
   cross-sections, measured on the sample skin and on the target skin alike.
3. **Template map** (template.TemplateMap): sample points go to the same bone-cylindrical or body
   coordinates on the target; muscles keep the fraction of their limb's cross-section
   (muscles.transfer_muscles).
4. **Under the skin** (muscles.lay_under_skin): the biceps's belly over the lower two thirds of
   the humerus, its front the build's fat depth under the skin.
5. **Inside the skin** (muscles.fit_inside): muscles that reach too close to the target skin are
   shrunk or pushed deeper.

Then the output layer over the input (writer.rig_stage), with each muscle's binding limited to the
chosen arm's side of the body (eligibility).

Modules: roles (role guessing), joint_map (JSON inputs), surface (the target skin as a triangle
surface), template (frames and the map), target (the rigged stage's arm), muscles (transfer and
fit), eligibility (which skin binds to which muscle), writer (the command).
"""

from .roles import ROLES, guess_roles, resolve_roles, split_side
from .writer import RigReport, rig_file, rig_stage

__all__ = ["ROLES", "RigReport", "guess_roles", "resolve_roles", "rig_file", "rig_stage", "split_side"]
