"""jumpcli: plan, track and measure dynamic aerial motions for the MIT Mini Cheetah.

Pipeline (each stage a frozen dataclass): motion spec -> reference -> plan
(trajectory + Riccati) -> controller -> rollout -> metrics -> report.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
