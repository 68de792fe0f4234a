"""An independent check of the slip model: plans and runs replayed in MuJoCo.

:func:`verify` drives rigid bodies on a tray with a plan's or a run's motion and reports
how far each object slid, turned and tilted, and whether it tipped
(:mod:`slipplan.physics.verify`; the rig: :mod:`slipplan.physics.rig`; the motion:
:mod:`slipplan.physics.motion`; ``docs/verify.md``). MuJoCo is an optional extra,
``pip install "slipplan[physics]"``; it is imported only when a replay runs.
"""

from slipplan.physics.motion import TrayMotion, read_csv
from slipplan.physics.verify import BodyResult, Verification, verify, verify_motion

__all__ = ["verify", "verify_motion", "Verification", "BodyResult", "TrayMotion", "read_csv"]
