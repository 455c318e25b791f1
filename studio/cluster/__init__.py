"""Work that outgrows one host, on a Ray cluster: the evaluation sweep's trials and scripted
collection's episodes as Ray tasks (docs/scale-out.md).

Ray is imported only here and only when `--ray` is given: the local path (a process pool on
one host) stays the default and never loads it. Nothing assumes a disk the nodes share: a
checkpoint travels to the workers through Ray's object store, and a recorded episode comes
back through it as bytes that the driver writes into the dataset.
"""
