"""Robot decision code: DIMT steering, the modified DIMT-RRT, the ring controller.

May import ``world``; never imported by it.
"""
