"""Road profiles under the half-car's wheels (ROS-free core) and the road node.

Every road is a *spatial* profile h(s) [m] driven at a constant speed V
[m/s]: the front wheel is at s = V t, the rear wheel one wheelbase L behind
it, at s = V t - L, and h(s) = 0 for s < 0 (the car starts on flat road, so
the rear wheel meets the profile L/V later; SPEC section 8).  The rate under
a wheel is dz/dt = V h'(s).

Every road object has ``sample(t) -> (z, z_rate)``: two new float arrays of
shape (2,), ``[front, rear]`` road height z01, z02 [m] and their rates
[m/s], at time `t` [s]; and ``values(t)``, the same four numbers as floats.

===================  =============================================  ===========
road                 profile h(s)                                    paper
===================  =============================================  ===========
`BumpRoad`           (H/2)(1 - cos(2 pi s / l)) for 0 <= s <= l       eq. (34)
`SineRoad`           A sin(2 pi f s / V) for s >= 0                   eq. (35)
`RandomRoad`         ISO 8608 class A-H, filtered white noise         eq. (36)
`TabulatedRoad`      replay of recorded samples (a bag's road/profile)
===================  =============================================  ===========

Modules: `parameters` (the ``road_node`` ParamSpecs), `iso8608` (classes, PSD,
`RandomRoad`), `grid` (its compiled interpolant), `shapes` (`BumpRoad`,
`SineRoad`), `tabulated` (`TabulatedRoad`), `base` (the shared `Road` and field
checks), `factory` (`make_road` from parameter values), `stack` (`stack_roads`,
`sample_series`), `road_node` (the ROS node).  The mathematics and the choices
the paper leaves open are in docs/roads.md.
"""
