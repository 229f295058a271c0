"""The node graph: starting it (launcher, process, graph files) and driving it from a supervisor
(client, backend: the cell and agent of ``episode.run_episode`` over ROS 2)."""
