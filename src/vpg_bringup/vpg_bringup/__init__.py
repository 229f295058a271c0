"""The vpg command: launcher of the node graph, training, evaluation, benchmarks and bag tools."""
