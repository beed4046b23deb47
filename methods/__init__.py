"""Built-in method plugins (installed as ``gabril_bench_methods``), written against the public plugin API."""
