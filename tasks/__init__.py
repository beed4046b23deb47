"""Built-in task plugins (installed as ``gabril_bench_tasks``)."""
