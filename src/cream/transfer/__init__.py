"""Knowledge transfer: the solver transplant and teacher files (the tensor loss: cream.losses)."""

__all__ = [
    # the modules other packages may import (cream.transfer.<module>); any other module is the package's own
    "teacher_cache",
    "teacher_supply",
    "transplant",
]
