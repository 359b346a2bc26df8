"""What a localization method is to the tracker: :class:`~tracking.methods.spec.MethodSpec`, the method registry
(the single source of the list of methods), the vehicle methods of 000, the robot's SIMO RSS of 001/002, and the
observation functions h(x) = G(P(x)) the filters call."""
