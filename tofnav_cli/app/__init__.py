"""The application layer: the workflows the commands run, over the algorithm packages."""
