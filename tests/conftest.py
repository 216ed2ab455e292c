"""Suite-wide order: the slowest file first. `pytest -n 2` (the README's command) hands whole files to two
workers (`--dist loadfile`: each file's fixtures are built once, and the signal table's stop times are never
measured beside another of its own cases); started first, the longest file ends with the rest."""

SLOWEST = ("tests/test_signal_table.py",)  # 55 commands started and stopped: about 5 min of one core


def pytest_collection_modifyitems(items):
    items.sort(key=lambda item: not item.nodeid.startswith(SLOWEST))  # a stable sort: the rest keep their order
