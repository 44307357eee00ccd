"""The collective-motion control law: pure functions, no I/O, no clock reads.

``distributed_step`` is the robust law for real drones; ``paper_step`` reproduces the seed
paper's appendix. Both are vectorised so that the daemon (one vehicle) and the offline
simulator (the whole swarm) run the same code.
"""

from companion.law.distributed import distributed_step
from companion.law.paper import PaperStep, paper_converged, paper_step, robot_separation
from companion.law.params import DistributedParams, LawParams, PaperParams
from companion.law.types import Egos, LawOutput, LawState, Neighbours, RingTarget

__all__ = [
    "DistributedParams",
    "Egos",
    "LawOutput",
    "LawParams",
    "LawState",
    "Neighbours",
    "PaperParams",
    "PaperStep",
    "RingTarget",
    "distributed_step",
    "paper_converged",
    "paper_step",
    "robot_separation",
]
