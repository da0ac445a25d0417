"""Reproducing the paper: experiment matrices, runner, results store, tables."""
