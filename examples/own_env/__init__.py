"""An environment of one's own and its task, registered from outside the platform's registry:
``beacon.py`` defines the environment, ``tasks.py`` registers it (README.md, "Your own environment")."""
