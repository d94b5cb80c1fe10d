"""The black-box optimisers: a library over a box and a batched cost, that knows nothing of
UAVs (it imports no other room of :mod:`baselines`).

- :mod:`.base`: the ask/tell loop every optimiser shares, the result type, validation;
- :mod:`.minimize`: the registry :data:`OPTIMIZERS` and :func:`minimize`;
- one module per algorithm, with its compiled kernels beside it: :mod:`.gwo`, :mod:`.wpa`
  (:mod:`.wpa_kernels`), :mod:`.pso`, :mod:`.afsa` (:mod:`.afsa_kernels`), :mod:`.ga`
  (:mod:`.ga_kernels`);
- :mod:`.box_kernels`: the loop's own kernels (clipping to the box, finding a NaN cost);
- :mod:`.numpy_kernels`: numpy's ``maximum``, ``minimum`` and ``sum``, compiled to the
  bit, which these kernels and the planners' path cost call.

The public names (:func:`minimize`, :data:`OPTIMIZERS`, the classes) are exported by
:mod:`baselines` itself: ``from baselines import minimize, OPTIMIZERS``.
"""
