"""The operators' one error report (``parcel3d.ui.reports.reports_errors``): a Parcel3DError (or an extra type
asked for) becomes one ERROR report naming the problem and {"CANCELLED"}; anything else still propagates."""

from types import SimpleNamespace

import pytest

pytestmark = pytest.mark.blender
bpy = pytest.importorskip("bpy", reason="bpy (Blender as a Python module) is not installed")


class _Reporter:
    """Stands in for an operator: records what it reports."""

    def __init__(self, **props):
        self.reports = []
        self.__dict__.update(props)

    def report(self, kinds, message):
        self.reports.append((set(kinds), message))


def _one_error_line(fake) -> str:
    assert len(fake.reports) == 1
    kinds, message = fake.reports[0]
    assert kinds == {"ERROR"} and "\n" not in message and message
    return message


def test_the_decorator_reports_the_listed_errors_and_lets_others_through():
    from parcel3d.core.errors import ConfigError
    from parcel3d.ui.reports import reports_errors

    class Op(_Reporter):
        @reports_errors
        def execute(self, context):
            raise ConfigError("/x/preset.json", "has no key 'flaps'")

        @reports_errors(OSError, message=lambda self, exc: f"{self.filepath}: {exc}")
        def invoke(self, context, event):
            raise OSError(28, "No space left on device")

        @reports_errors
        def helper(self, context):
            raise KeyError("not ours")

        @reports_errors
        def fine(self, context):
            return {"FINISHED"}

    op = Op(filepath="/out/p.json")
    assert op.execute(None) == {"CANCELLED"}
    assert "preset.json" in _one_error_line(op) and "flaps" in _one_error_line(op)
    op.reports.clear()
    assert op.invoke(None, None) == {"CANCELLED"}
    assert _one_error_line(op) == "/out/p.json: [Errno 28] No space left on device"
    op.reports.clear()
    with pytest.raises(KeyError):
        op.helper(None)
    assert op.fine(None) == {"FINISHED"} and op.reports == []
    # Blender checks execute(self, context) / invoke(self, context, event) argument counts at registration
    assert Op.execute.__code__.co_argcount == 2 and Op.invoke.__code__.co_argcount == 3
    assert Op.execute.__name__ == "execute"


def test_import_preset_of_a_missing_file_reports_and_cancels(blender, tmp_path):
    from parcel3d.ui.ops_presets import PARCEL3D_OT_import_preset

    missing = tmp_path / "nope.json"
    with pytest.raises(RuntimeError, match="nope.json"):  # in the background an ERROR report raises
        bpy.ops.parcel3d.import_preset(kind="cardboard", filepath=str(missing))
    fake = _Reporter(kind="cardboard", filepath=str(missing))
    assert PARCEL3D_OT_import_preset.execute(fake, bpy.context) == {"CANCELLED"}
    assert "nope.json" in _one_error_line(fake)


def test_export_preset_to_an_unwritable_path_names_the_file(blender, tmp_path):
    from parcel3d.ui.ops_presets import PARCEL3D_OT_export_preset

    blocker = tmp_path / "a_file"
    blocker.write_text("")
    target = str(blocker / "sub" / "out.json")  # its parent is a file: OSError or Parcel3DError
    bpy.context.scene.parcel3d.cardboard_preset = "white_mailer"
    with pytest.raises(RuntimeError, match="out.json: "):
        bpy.ops.parcel3d.export_preset(kind="cardboard", filepath=target)
    fake = _Reporter(kind="cardboard", filepath=target)
    assert PARCEL3D_OT_export_preset.execute(fake, bpy.context) == {"CANCELLED"}
    assert _one_error_line(fake).startswith(f"{target}: ")


def test_load_scene_spec_of_a_missing_file_reports_and_cancels(blender, tmp_path):
    from parcel3d.ui.ops_scene import PARCEL3D_OT_load_scene_spec

    settings = bpy.context.scene.parcel3d
    settings.spec_path = str(tmp_path / "gone.jsonl")
    with pytest.raises(RuntimeError, match="gone.jsonl"):
        bpy.ops.parcel3d.load_scene_spec()
    fake = _Reporter()
    assert PARCEL3D_OT_load_scene_spec.execute(fake, SimpleNamespace(scene=bpy.context.scene)) == {"CANCELLED"}
    assert "gone.jsonl" in _one_error_line(fake)
