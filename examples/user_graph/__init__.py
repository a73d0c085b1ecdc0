"""A graph of your own for dcomm's graph task, outside the package: ``graphs.load`` builds it.

With this folder's parent on ``PYTHONPATH``, ``dcomm task.loader=user_graph.graphs:load`` trains the
GAT on it with the graph's own split, and ``task.split.kind=random`` draws a random split instead.
No plugin is needed: dcomm imports the loader by its path.
"""
