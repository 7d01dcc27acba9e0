"""The template scope look-up by frame (drake_pio.systems.conventions) gives pydrake's answer."""

from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import cpp_template
from pydrake.symbolic import Expression
from pydrake.systems import scalar_conversion
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from drake_pio.systems.conventions import _template_scope_without_stack


def _template(name):
    @TemplateSystem.define(name)
    def Tmpl(T):
        class Impl(LeafSystem_[T]):
            def _construct(self, converter=None):
                LeafSystem_[T].__init__(self, converter)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, converter=converter)
        return Impl
    return Tmpl


def test_scopes_by_frame_equal_pydrakes_and_the_lookup_is_restored():
    originals = (cpp_template._get_module_from_stack, scalar_conversion._get_module_from_stack)
    slow, fast = _template("SlowScope_"), _template("FastScope_")
    for T in (float, AutoDiffXd, Expression):
        ref = slow[T]
        with _template_scope_without_stack():
            got = fast[T]
        assert got.ToScalarType._scope is ref.ToScalarType._scope
        assert got.ToScalarTypeMaybe._scope is ref.ToScalarTypeMaybe._scope
        assert got.ToScalarType._scope is scalar_conversion
    assert (cpp_template._get_module_from_stack,
            scalar_conversion._get_module_from_stack) == originals
    # the instantiations work: a float system converts and the copy is of the right type
    sys_ad = fast[float]().ToAutoDiffXd()
    assert isinstance(sys_ad, fast[AutoDiffXd])
