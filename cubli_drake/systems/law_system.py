"""A law as one Drake LeafSystem: named ports, one discrete state, a periodic update.

``LawSystem(law)`` declares an input port per law input and an output port per law
output (under the law's port names), the law's state as one discrete state group, the
periodic update at the law's period and, for laws that have one, an initialization
update.  It holds no logic of its own: every value is the law's.

It is a ``TemplateSystem`` (as in the underactuated course): the same law runs on
doubles and on AutoDiffXd, so Drake's ``Linearize`` differentiates it.
"""

import functools

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem


def port_prerequisites(system, law, output: str):
    """What an output port's value depends on: the state, and the inputs (feedthrough
    outputs) and the time (time outputs) where the law says so."""
    prereq = {system.xd_ticket()}
    if output in law.feedthrough:
        prereq.add(system.all_input_ports_ticket())
    if output in law.time_outputs:
        prereq.add(system.time_ticket())
    return prereq


@TemplateSystem.define("LawSystem_")
def LawSystem_(T):

    class Impl(LeafSystem_[T]):
        def _construct(self, law, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self.law = law
            self.set_name(law.name)
            self._inputs = [(p.name, self.DeclareVectorInputPort(p.name, p.size)) for p in law.inputs]
            x0 = np.asarray(law.initial_state(), float)
            self._stateful = x0.size > 0
            if self._stateful:
                self.DeclareDiscreteState(x0)
                self.DeclarePeriodicDiscreteUpdateEvent(law.period, law.offset, self._update)
                if law.initializes:
                    self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
            self._reads_inputs = bool(law.feedthrough)
            for i, p in enumerate(law.outputs):
                self.DeclareVectorOutputPort(p.name, p.size, functools.partial(self._calc, i),
                                             prerequisites_of_calc=port_prerequisites(self, law, p.name))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.law, converter=converter)

        def _u(self, context):
            return {name: port.Eval(context) for name, port in self._inputs}

        def _x(self, context):
            if not self._stateful:
                return np.zeros(0)
            return context.get_discrete_state(0).CopyToVector()

        def _update(self, context, discrete_state):
            discrete_state.set_value(0, self.law.update(self._x(context), self._u(context),
                                                        context.get_time()))

        def _initialize(self, context, discrete_state):
            discrete_state.set_value(0, self.law.initialize(self._x(context), self._u(context),
                                                            context.get_time()))

        def _calc(self, index, context, output):
            u = self._u(context) if self._reads_inputs else {}
            output.SetFromVector(self.law.output(self._x(context), u, context.get_time())[index])

    return Impl


LawSystem = LawSystem_[None]
