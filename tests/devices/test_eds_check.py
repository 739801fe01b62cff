"""What :mod:`hydrahil.devices.eds_check` says of an object dictionary built in code."""
import canopen
from canopen.objectdictionary import ODVariable, datatypes

from hydrahil.devices.eds_check import Need, eds_problems

CONTROL_WORD = Need(0x6040, 0, "control word", (datatypes.UNSIGNED16,), write=True)


def dictionary_with(var: ODVariable) -> canopen.ObjectDictionary:
    od = canopen.ObjectDictionary()
    od.add_object(var)
    return od


def test_an_object_of_another_data_type_is_named_with_both_types():
    var = ODVariable("Controlword", 0x6040)
    var.data_type, var.access_type = datatypes.INTEGER8, "rw"
    assert eds_problems(dictionary_with(var), [CONTROL_WORD]) == [
        "0x6040 (control word) as INTEGER8, not UNSIGNED16"]


def test_an_object_without_a_data_type_is_a_problem_not_an_error():
    var = ODVariable("Controlword", 0x6040)   # built in code: no data type given
    var.access_type = "rw"
    assert eds_problems(dictionary_with(var), [CONTROL_WORD]) == [
        "0x6040 (control word) as no data type, not UNSIGNED16"]
