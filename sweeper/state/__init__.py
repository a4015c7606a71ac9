"""The durable state that workers share: the storage (``storage``: one URL for Optuna's studies and
the results tables), Optuna's studies (``studies``) and the ``--config`` files they record
(``study_files``), workers and leases (``leases``), results kept while the database refuses them
(``pending``), merging a shared file's studies (``merge``), and riding out a database outage
(``outage``).

May import: the top-level modules, ``studies``, ``db``.
"""
