"""The model-mediated link ``mm`` (DESIGN.md §10): the network carries the teleoperator's
estimate of the environment and the operator's position, never power variables.

* :mod:`.budget` - the byte budget: at most raw's bytes per second divided by ``k`` on each path.
* :mod:`.estimator` - recursive least squares of a unilateral spring-damper on contact data.
* :mod:`.render` - the operator's local rendering of that model, passive by a stiffness bound
  and a time-domain passivity controller whose observer is the energy tank.
* :mod:`.codec` - the two paths' encoders and the decoder, framed like the event codecs.
"""
