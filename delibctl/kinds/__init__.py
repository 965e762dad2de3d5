"""Study kinds: what the store can hold and a report can be about, one part per kind.

A row of the store's studies table says its ``kind`` and its ``parent`` (revision 0008). Each
kind a user can report is a :class:`~delibctl.kinds.base.StudyKind` registered in
``delibctl.registry.STUDY_KINDS`` (plugins: the entry-point group ``delibctl.study_kinds``);
``studies list``, ``report`` and the notebook API ask the registry, never a name. This package
is an outer layer: it may import the experiments (what a kind runs and summarises) and the
report (what it draws), and nothing imports it but through the registry.
"""
