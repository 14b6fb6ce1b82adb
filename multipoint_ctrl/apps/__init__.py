"""The applications built on the multipoint_ctrl library; nothing in the library imports them.

``paper``: the paper's experiments (``multipoint-ctrl reproduce``, ``cases``); ``demos``: obstacle
scenes beyond the paper; ``sweep``: scenario sweeps on Dask; ``report``: figures and HTML report
pages of every run; ``nodes``: robot nodes and their points files (``multipoint-ctrl lcm``);
``cli``: the ``multipoint-ctrl`` command; ``scenarios``: the scenario constants they share;
``output``: run folders that always hold one complete run.

Some need optional dependencies: ``sweep`` the ``[sweep]`` extra (Dask, pyarrow, tqdm), ``report``
the ``[report]`` extra (matplotlib, Jinja2); YAML points files PyYAML, which Drake requires.
"""
