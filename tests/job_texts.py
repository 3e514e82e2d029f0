"""Job-file texts the tests plan: the tiny saddle job and the tool it cuts with."""


def ball_tool(*, shank_diameter: float | None = None) -> str:
    """The demo's 6 mm ball end mill as a ``[tool]`` table, gauge length 60 mm (with
    ``shank_diameter`` when given)."""
    shank = "" if shank_diameter is None else f"shank_diameter = {shank_diameter!r}\n"
    return ('[tool]\ntype = "ball"\ndiameter = 6.0\nflute_length = 12.0\noverall_length = 50.0\n'
            + shank + "gauge_length = 60.0\n")


#: :func:`ball_tool` without a shank diameter (the tool's default).
BALL_TOOL = ball_tool()


def tiny_saddle(*, name: str = "tiny", toolpath: str = "",
                tail: str = "[collision]\nenabled = false\n") -> str:
    """A 20 mm saddle at coarse tolerances with :data:`BALL_TOOL`: a plan in seconds.

    ``toolpath``: lines added to its ``[toolpath]`` table; ``tail``: the tables after
    it (by default collision checking off).
    """
    return (f'\n[job]\nname = "{name}"\n[surface]\ngenerator = "saddle"\n'
            "params = { size = 20.0, height = 2.0 }\n" + BALL_TOOL
            + "[toolpath]\nchord_tol = 0.05\nscallop_height = 0.5\n" + toolpath + tail)
