"""The teacher's labels on disk: ``build`` labels a corpus (the producer), ``format`` is the
on-disk contract (settings, index, registry checks) that the model's reader imports."""
