"""Job-file texts the tests plan: the tiny saddle job and the tool it cuts with."""

#: The demo's 6 mm ball end mill, gauge length 60 mm.
BALL_TOOL = """[tool]
type = "ball"
diameter = 6.0
flute_length = 12.0
overall_length = 50.0
gauge_length = 60.0
"""


def tiny_saddle(*, name: str = "tiny", toolpath: str = "",
                tail: str = "[collision]\nenabled = false\n") -> str:
    """A 20 mm saddle at coarse tolerances with :data:`BALL_TOOL`: a plan in seconds.

    ``toolpath``: lines added to its ``[toolpath]`` table; ``tail``: the tables after
    it (by default collision checking off).
    """
    return (f'\n[job]\nname = "{name}"\n[surface]\ngenerator = "saddle"\n'
            "params = { size = 20.0, height = 2.0 }\n" + BALL_TOOL
            + "[toolpath]\nchord_tol = 0.05\nscallop_height = 0.5\n" + toolpath + tail)
