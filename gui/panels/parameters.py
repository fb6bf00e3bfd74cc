"""Parameters dock: every param of engine.params, grouped by stage, built from the fields' metadata
(unit, meaning, limits). Each group has "Re-run from here"; the panel can reset, load and save TOML.
The project group is edited in the Project properties dialog instead (it does not change detection).
"""
from __future__ import annotations

import dataclasses
import html

from PySide6.QtCore import Signal
from PySide6.QtWidgets import (QCheckBox, QDoubleSpinBox, QFileDialog, QFormLayout, QGroupBox, QHBoxLayout,
                               QLabel, QLineEdit, QPushButton, QScrollArea, QSpinBox, QToolBox, QVBoxLayout,
                               QWidget)

from cloud2ifc.engine.params import GROUPS, Params, ParamsError, describe, set_value

#: Stage groups shown in the dock, in pipeline order.
STAGE_GROUPS = [g for g in GROUPS if g != "project"]
TITLES = {"io": "Reading", "preprocess": "Preprocessing", "slabs": "Slabs", "storeys": "Storeys",
          "plan": "Plan raster", "walls": "Walls", "elevation": "Wall elevations", "openings": "Openings",
          "spaces": "Spaces"}


def _decimals(info: dict) -> int:
    default = info["default"]
    if isinstance(default, float) and default != 0 and abs(default) < 0.01:
        return 4
    return 3


def parameter_label(name: str, unit: str) -> str:
    """"min width [m]" for min_width_m in m: the name's unit suffix is not said twice."""
    words = name.split("_")
    if unit and len(words) > 1 and words[-1] == unit:
        words = words[:-1]
    return " ".join(words) + (f" [{unit}]" if unit else "")


class ParametersPanel(QWidget):
    rerunRequested = Signal(str)          # params group name
    paramsChanged = Signal()
    message = Signal(str)                 # for the log
    loadFailed = Signal(str)              # a parameters file refused: the window shows why

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("parametersPanel")
        self.params = Params()
        self._editors: dict[tuple[str, str], QWidget] = {}
        self._setting = False
        buttons = QHBoxLayout()
        for text, slot, tip in (("Defaults", self.reset_to_defaults, "Reset every parameter to its default"),
                                ("Load...", self._load_dialog, "Load parameters from a TOML file"),
                                ("Save...", self._save_dialog, "Save the parameters as TOML")):
            button = QPushButton(text)
            button.setToolTip(tip)
            button.clicked.connect(slot)
            buttons.addWidget(button)
        self.toolbox = QToolBox()
        for group in STAGE_GROUPS:
            self.toolbox.addItem(self._group_page(group), TITLES.get(group, group))
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addLayout(buttons)
        layout.addWidget(self.toolbox, 1)
        self.toolbox.setCurrentIndex(STAGE_GROUPS.index("openings"))

    def _group_page(self, group: str) -> QWidget:
        box = QGroupBox()
        form = QFormLayout(box)
        form.setRowWrapPolicy(QFormLayout.DontWrapRows)
        for info in describe(group):
            editor = self._editor(group, info)
            label = QLabel(parameter_label(info["name"], info["unit"]))
            tip = f"<b>{group}.{info['name']}</b><br>{html.escape(info['doc'])}"
            if info["min"] is not None or info["max"] is not None:
                tip += f"<br>range {info['min']} .. {info['max']} {info['unit']}"
            tip += f"<br>default {info['default']}"
            label.setToolTip(tip)
            editor.setToolTip(tip)
            form.addRow(label, editor)
            self._editors[(group, info["name"])] = editor
        rerun = QPushButton("Re-run from here")
        rerun.setObjectName(f"rerun_{group}")
        rerun.setToolTip(f"Re-run the {TITLES.get(group, group).lower()} stage and the stages after it "
                         "from the cached results of the earlier stages")
        rerun.clicked.connect(lambda _=False, g=group: self.rerunRequested.emit(g))
        form.addRow(rerun)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(box)
        return scroll

    def _editor(self, group: str, info: dict) -> QWidget:
        kind, name = info["type"], info["name"]
        lo = info["min"] if info["min"] is not None else -1e12
        hi = info["max"] if info["max"] is not None else 1e12
        if kind is bool:
            editor = QCheckBox()
            editor.toggled.connect(lambda v, g=group, n=name: self._edited(g, n, bool(v)))
        elif kind is int:
            editor = QSpinBox()
            editor.setRange(int(max(lo, -2**31 + 1)), int(min(hi, 2**31 - 1)))
            editor.valueChanged.connect(lambda v, g=group, n=name: self._edited(g, n, int(v)))
        elif kind is float:
            editor = QDoubleSpinBox()
            editor.setDecimals(_decimals(info))
            editor.setRange(float(lo), float(hi))
            editor.setSingleStep(max(abs(info["default"]) / 10, 10 ** -_decimals(info)) if info["default"] else 0.01)
            editor.valueChanged.connect(lambda v, g=group, n=name: self._edited(g, n, float(v)))
        else:
            editor = QLineEdit()
            editor.editingFinished.connect(lambda e=editor, g=group, n=name: self._edited(g, n, e.text()))
        return editor

    # -- values ----------------------------------------------------------------------------
    def set_params(self, params: Params) -> None:
        """Show `params` (the panel edits this object in place)."""
        self.params = params
        self._setting = True
        for (group, name), editor in self._editors.items():
            value = getattr(getattr(params, group), name)
            if isinstance(editor, QCheckBox):
                editor.setChecked(bool(value))
            elif isinstance(editor, (QSpinBox, QDoubleSpinBox)):
                editor.setValue(value)
            else:
                editor.setText(str(value))
        self._setting = False

    def set_value(self, group: str, name: str, value) -> None:
        """Set one param as if the user typed it (for scripts and tests)."""
        editor = self._editors[(group, name)]
        if isinstance(editor, QCheckBox):
            editor.setChecked(bool(value))
        elif isinstance(editor, (QSpinBox, QDoubleSpinBox)):
            editor.setValue(value)
        else:
            editor.setText(str(value))
            self._edited(group, name, str(value))

    def editor(self, group: str, name: str) -> QWidget:
        return self._editors[(group, name)]

    def _edited(self, group: str, name: str, value) -> None:
        if self._setting:
            return
        try:
            set_value(getattr(self.params, group), group, name, value, source="Parameters")
        except ParamsError as exc:
            self.message.emit(str(exc))
            self.set_params(self.params)
            return
        self.paramsChanged.emit()

    def reset_to_defaults(self) -> None:
        defaults = Params()
        for group in STAGE_GROUPS:
            for f in dataclasses.fields(getattr(defaults, group)):
                setattr(getattr(self.params, group), f.name, getattr(getattr(defaults, group), f.name))
        self.set_params(self.params)
        self.paramsChanged.emit()

    def load_toml(self, path: str) -> None:
        loaded = Params.from_toml(path)
        for group in STAGE_GROUPS:
            setattr(self.params, group, getattr(loaded, group))
        self.set_params(self.params)
        self.paramsChanged.emit()
        self.message.emit(f"parameters loaded from {path}")

    def load_file(self, path: str) -> bool:
        """Load parameters from `path`; a file that cannot be used (missing, not TOML, a bad or
        contradictory value) is reported by `loadFailed` and leaves the parameters as they were."""
        try:
            self.load_toml(path)
        except ParamsError as exc:
            self.loadFailed.emit(str(exc))
            return False
        return True

    def _load_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Load parameters", "", "TOML (*.toml)")
        if path:
            self.load_file(path)

    def _save_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save parameters", "params.toml", "TOML (*.toml)")
        if path:
            self.params.to_toml(path)
            self.message.emit(f"parameters saved to {path}")
