"""The CMG array and its kinematics: geometry and builders, one state and N states, singularity, atlas.

:mod:`~qpsteer.model.array` (:class:`~qpsteer.model.array.CMGArray`, :func:`~qpsteer.model.array.pyramid`),
:mod:`~qpsteer.model.builders` (cones, roofs, boxes, custom arrays), :mod:`~qpsteer.model.kinematics`
(one state: :class:`~qpsteer.model.kinematics.ArrayState`) and :mod:`~qpsteer.model.kinematics_batch`
(N states: :class:`~qpsteer.model.kinematics_batch.BatchState`), :mod:`~qpsteer.model.singularity`
(measures, null vectors, gradients), :mod:`~qpsteer.model.atlas` (the singular surfaces) and
:mod:`~qpsteer.model.symbolic` (the CasADi kinematics). Nothing here imports a law.
"""
