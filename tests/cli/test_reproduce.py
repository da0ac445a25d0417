"""``poil reproduce``'s command line (``poil.cli.reproduce``)."""


def test_the_recorded_command_leaves_the_deadline_out():
    from poil.cli.reproduce import _without_deadline

    argv = [
        "reproduce",
        "table2",
        "--deadline",
        "2h",
        "--scale",
        "full",
        "--deadline=3h",
        "--resumable",
    ]
    assert _without_deadline(argv) == ["reproduce", "table2", "--scale", "full"]
