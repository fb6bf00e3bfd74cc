"""validate_ifc: schema and where-rule errors of an IFC file (ifcopenshell.validate --rules)."""
from __future__ import annotations

import ast
import os
import threading

import logging

import ifcopenshell
import ifcopenshell.validate

try:  # an ifcopenshell internal: the cache below is only an optimisation
    import ifcopenshell.express.rule_executor as rule_executor
except ImportError:
    rule_executor = None

from cloud2ifc.engine.errors import InputError

# ifcopenshell re-parses and assert-rewrites the whole schema's rule module on every call (about 7 s
# per file); the compiled rules do not depend on the file, so keep them per schema for the process.
_COMPILED_RULES: dict[str, object] = {}
_RULES_LOCK = threading.Lock()
log = logging.getLogger(__name__)


def validate_ifc(path_or_file) -> list[str]:
    """Errors found by ifcopenshell.validate with EXPRESS rules, one line each ("#12=IfcWall(...): ...");
    an empty list means valid. Accepts a path or an open ifcopenshell.file."""
    if isinstance(path_or_file, ifcopenshell.file):
        model = path_or_file
    else:
        try:
            model = ifcopenshell.open(os.fspath(path_or_file))
        except (OSError, RuntimeError) as exc:
            raise InputError(path_or_file, f"cannot open IFC: {exc}") from None
    logger = ifcopenshell.validate.json_logger()
    with _RULES_LOCK:
        if rules_cache_supported():
            _validate_with_cached_rules(model, logger)
        else:
            log.info("ifcopenshell %s: rule executor internals not found, validating without the rule cache "
                     "(about 7 s per file)", ifcopenshell.version)
            ifcopenshell.validate.validate(model, logger, express_rules=True)
    errors = []
    for statement in logger.statements:
        if statement["level"] not in ("error", "critical"):
            continue
        instance = statement.get("instance")
        where = f"{instance}: " if instance is not None else ""
        errors.append(f"{where}{statement['message']}".replace("\n", " "))
    return errors


def rules_cache_supported() -> bool:
    """Whether this ifcopenshell's rule executor parses its rules with the module-level `ast`
    (the hook the rule cache uses); False after an upgrade that changed it."""
    return rule_executor is not None and getattr(rule_executor, "ast", None) is ast \
        and callable(getattr(rule_executor, "ast").parse)


def _validate_with_cached_rules(model: ifcopenshell.file, logger) -> None:
    """ifcopenshell.validate.validate(express_rules=True), compiling the schema's rules only once."""
    schema = model.schema_identifier
    cached = _COMPILED_RULES.get(schema)

    class _Parser:  # rule_executor calls ast.parse then compile: hand it an empty tree when cached
        def __getattr__(self, name):  # everything else is the real ast module
            return getattr(ast, name)

        @staticmethod
        def parse(source):
            return ast.Module(body=[], type_ignores=[]) if cached is not None else ast.parse(source)

    def _compile(tree, name, mode):
        if cached is not None:
            return cached
        code = compile(tree, name, mode)
        _COMPILED_RULES[schema] = code
        return code

    had_compile = "compile" in vars(rule_executor)
    original_compile = vars(rule_executor).get("compile")
    rule_executor.ast, rule_executor.compile = _Parser(), _compile
    try:
        ifcopenshell.validate.validate(model, logger, express_rules=True)
    finally:
        rule_executor.ast = ast
        if had_compile:
            rule_executor.compile = original_compile
        else:
            del rule_executor.compile
