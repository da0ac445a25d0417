"""The results store (``poil.reproduce.store``): what names a row's group."""

from poil.reproduce import experiments as ex


def test_a_store_row_names_one_group():
    """The store keeps a vanished group's rows by (method, task, dataset, selection): in every
    preset each of those belongs to one group."""
    for exp in ex.EXPERIMENTS.values():
        owner = {}
        for group in ex.groups(exp.cells):
            for c in group.cells:
                key = (c.method, c.task, c.data.dataset_id, c.selection)
                assert owner.setdefault(key, group.key) == group.key, (exp.name, key)
