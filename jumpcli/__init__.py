"""jumpcli: plan, track and measure dynamic aerial motions for quadruped robots (the MIT Mini Cheetah, a
Unitree Go1-class robot, or yours).

Pipeline (each stage a frozen dataclass): motion spec -> reference -> plan
(trajectory + Riccati) -> controller -> rollout -> metrics -> report.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
