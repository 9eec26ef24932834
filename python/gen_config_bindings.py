#!/usr/bin/env python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Generates the pybind11 bindings of every Config struct (and every enum) of the library headers.

The Python config objects are the C++ structs themselves (pybind11 classes with one read-write
attribute per field), so each default is still stated once, in the header. This script only reads the
field names and their `///` comments, which become the docstrings. It runs at build time, so a field
added to a header appears in Python with the next build.

Bound: every `struct` whose name ends in `Config` or `Options` (read-write), the result structs of
RESULT_ROOTS (read-only), every struct those hold (EdgeWeights in MapConfig), and every `enum class`
(top level or nested in a bound struct). A statement it cannot read is skipped with a warning, never
guessed.

Usage: gen_config_bindings.py OUTPUT.cpp SOURCE_ROOT HEADER...
"""
import re
import sys
from pathlib import Path

IDENT = r"[A-Za-z_]\w*"
# Result structs bound whole (read-only), with the structs they hold: the mapper's.
RESULT_ROOTS = ("MapResult", "EdgeRecord", "PoseGraphResult")


def warn(msg):
    print(f"gen_config_bindings: {msg}", file=sys.stderr)


def split_code_comment(line):
    """Splits a line into code and its `//` comment (not inside a string or char literal)."""
    in_str = None
    i = 0
    while i < len(line):
        c = line[i]
        if in_str:
            if c == "\\":
                i += 2
                continue
            if c == in_str:
                in_str = None
        elif c in "\"'":
            in_str = c
        elif line.startswith("//", i):
            return line[:i], line[i:]
        i += 1
    return line, ""


def doc_text(comment):
    """The text of a `///` or `///<` comment; None for a plain `//` comment."""
    if comment.startswith("///<"):
        return comment[4:].strip()
    if comment.startswith("///"):
        return comment[3:].strip()
    return None


def top_level_split(text, sep=","):
    """Splits at `sep` outside (), [], {}, <>."""
    parts, depth, cur = [], 0, ""
    for c in text:
        if c in "([{<":
            depth += 1
        elif c in ")]}>":
            depth -= 1
        if c == sep and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += c
    parts.append(cur)
    return parts


def enum_values(body):
    values = []
    for part in top_level_split(body):
        name = part.split("=")[0].strip()
        if name:
            if not re.fullmatch(IDENT, name):
                return None
            values.append(name)
    return values


def declarator_name(decl):
    """The declared name of `type name [= init | {init}]`, or None."""
    # Cut the initializer: the first top-level '=' or '{'.
    depth = 0
    for i, c in enumerate(decl):
        if c in "(<[":
            depth += 1
        elif c in ")>]":
            depth -= 1
        elif depth == 0 and c in "={":
            decl = decl[:i]
            break
    m = re.search(rf"({IDENT})\s*(\[[^\]]*\])?\s*$", decl.strip())
    return m.group(1) if m else None


class Struct:
    def __init__(self, name, namespace, doc, header):
        self.name, self.namespace, self.doc, self.header = name, namespace, doc, header
        self.fields = []  # (name, doc)
        self.enums = []   # (name, values, doc)
        self.skipped = []  # why a field is left out


def parse_header(path, rel):
    """Returns (structs, enums) of one header; enums are (qualified name, values, doc, header)."""
    lines = Path(path).read_text().splitlines()
    structs, enums = [], []
    ns_stack = []  # namespace names (None for other braces at namespace level)
    pending_doc = []
    i = 0

    def namespace():
        return "::".join(n for n in ns_stack if n)

    while i < len(lines):
        code, comment = split_code_comment(lines[i])
        d = doc_text(comment)
        stripped = code.strip()
        at_namespace_level = bool(ns_stack) and all(ns_stack) and ns_stack[0].startswith("slidemap") \
            and "detail" not in namespace().split("::")
        if not stripped:
            if d is not None:
                pending_doc.append(d)
            elif not comment:
                pending_doc = []
            i += 1
            continue
        m_enum = re.match(rf"enum\s+class\s+({IDENT})\s*(:\s*[\w:]+\s*)?\{{(.*)", stripped)
        if m_enum and at_namespace_level:
            body, j = m_enum.group(3), i
            while "}" not in body:
                j += 1
                body += " " + split_code_comment(lines[j])[0]
            values = enum_values(body.split("}")[0])
            if values:
                enums.append((f"{namespace()}::{m_enum.group(1)}", m_enum.group(1), values, " ".join(pending_doc), rel))
            pending_doc = []
            i = j + 1
            continue
        m_struct = re.match(rf"struct\s+({IDENT})\s*\{{\s*$", stripped)
        if m_struct and at_namespace_level:
            name = m_struct.group(1)
            st = Struct(name, namespace(), " ".join(pending_doc), rel)
            pending_doc = []
            i = parse_struct_body(lines, i + 1, st)
            structs.append(st)
            continue
        m_ns = re.match(r"namespace\s+([\w:]+)\s*\{", stripped)
        first = True
        for c in code:
            if c == "{":
                ns_stack.append(m_ns.group(1) if (m_ns and first) else None)
                first = False
            elif c == "}" and ns_stack:
                ns_stack.pop()
        pending_doc = []
        i += 1
    return structs, enums


def parse_struct_body(lines, i, st):
    """Reads fields until the struct's closing `};`. Returns the index after it."""
    doc, stmt, stmt_doc, depth, shared = [], "", [], 0, None
    while i < len(lines):
        code, comment = split_code_comment(lines[i])
        d = doc_text(comment)
        i += 1
        if not stmt and not code.strip():
            if comment.startswith("///<") and st.fields and not doc:
                # A trailing comment continued on the next line belongs to the field above.
                st.fields[-1][1] = (st.fields[-1][1] + " " + d).strip()
            elif d is not None:
                doc.append(d)
            elif not comment:
                doc, shared = [], None
            continue
        if depth == 0 and not stmt and code.strip().startswith("}"):
            return i
        stmt += " " + code
        if d is not None:
            stmt_doc.append(d)
        depth += code.count("{") - code.count("}")
        text = stmt.strip()
        head = text.split("{")[0]
        paren, equals = head.find("("), head.find("=")
        is_function = paren >= 0 and (equals < 0 or paren < equals)
        ended = depth == 0 and (text.endswith(";") or (is_function and text.endswith("}")))
        if not ended:
            continue
        before = len(st.fields)
        handle_statement(text, doc + stmt_doc, st)
        if doc and len(st.fields) > before:
            shared = st.fields[before]
        elif shared and len(st.fields) > before and not stmt_doc:
            # A field right under a documented one, without its own comment, shares that comment when
            # it names the field or the two names start alike (distinct_translation_m, distinct_rotation_deg).
            name = st.fields[-1][0]
            if f"`{name}`" in shared[1] or name.split("_")[0] == shared[0].split("_")[0]:
                st.fields[-1][1] = f"See `{shared[0]}`."
        doc, stmt, stmt_doc = [], "", []
    warn(f"{st.header}: struct {st.name} not closed")
    return i


def handle_statement(text, doc, st):
    text = text.rstrip(";").strip()
    docstring = " ".join(doc)
    m_enum = re.match(rf"enum\s+class\s+({IDENT})\s*\{{([^}}]*)\}}\s*(.*)$", text, re.S)
    if m_enum:
        values = enum_values(m_enum.group(2))
        if values:
            st.enums.append((m_enum.group(1), values, docstring))
        rest = m_enum.group(3).strip()
        if rest:
            name = declarator_name(rest)
            if name:
                st.fields.append([name, docstring, m_enum.group(1)])
        return
    if re.match(r"(static|using|friend|typedef|template|struct|class|enum|constexpr|mutable|public|private)\b", text):
        return
    head = text.split("=")[0].split("{")[0]
    if "(" in head or "operator" in head:
        return  # a member function or constructor
    decls = top_level_split(text)
    first = declarator_name(decls[0])
    if not first:
        warn(f"{st.header}: {st.name}: cannot read '{text[:60]}'")
        return
    type_text = decls[0].split("=")[0].split("{")[0].strip()
    if "[" in type_text[type_text.rfind(first):]:
        st.skipped.append(f"{st.header}: {st.name}.{first}: a C array, not bound")
        return
    type_text = type_text[: type_text.rfind(first)].strip()
    if re.search(r"\bconst\b|[&*]|unique_ptr|atomic|mutex|thread", type_text):
        # Not assignable (or not a value): a binding would not compile; leave it out, loudly.
        st.skipped.append(f"{st.header}: {st.name}.{first}: type '{type_text}' is not bound")
        return
    st.fields.append([first, docstring, type_text])
    for extra in decls[1:]:
        name = declarator_name(" " + extra)
        if name:
            st.fields.append([name, docstring, type_text])


def raw(s):
    s = s.replace(")doc\"", ") doc\"")
    return f'R"doc({s})doc"'


def main():
    out_path, root, headers = sys.argv[1], Path(sys.argv[2]), sys.argv[3:]
    structs, enums = [], []
    for h in sorted(headers):
        rel = str(Path(h).resolve().relative_to(root.resolve()))
        s, e = parse_header(h, rel)
        structs += s
        enums += e
    names = {}
    for s in structs:
        if s.name in names:
            warn(f"struct {s.name} in {s.header} and {names[s.name]}: keeping the first")
            continue
        names[s.name] = s.header
    by_name = {s.name: s for s in structs if names.get(s.name) == s.header}
    # Configs are read-write; the results the module hands over whole (RESULT_ROOTS) read-only; and so
    # is every struct a selected struct holds, in the same mode (read-write wins).
    mode = {n: "rw" for n in by_name if re.search(r"(Config|Options)$", n)}
    mode.update({n: "ro" for n in RESULT_ROOTS if n in by_name and n not in mode})
    changed = True
    while changed:
        changed = False
        for n in list(mode):
            for _, _, type_text in by_name[n].fields:
                for ident in re.findall(IDENT, type_text):
                    if ident in by_name and (ident not in mode or (mode[n] == "rw" and mode[ident] == "ro")):
                        mode[ident] = mode[n]
                        changed = True
    structs = [s for s in structs if s.name in mode and by_name.get(s.name) is s]
    for s in structs:
        for msg in s.skipped:
            warn(msg)
    seen_enums = set()
    includes = sorted({s.header for s in structs} | {e[4] for e in enums})
    out = ["// Generated by python/gen_config_bindings.py from the library headers: do not edit.",
           "// SPDX-License-Identifier: GPL-3.0-or-later",
           "#include \"common.hpp\"", ""]
    out += [f'#include "{h}"' for h in includes]
    out += ["", "namespace py = pybind11;", "", "namespace slidemap::python {", "",
            "void bind_configs(py::module_& m) {"]
    for qual, name, values, doc, _ in enums:
        if name in seen_enums or name in names:
            warn(f"enum {qual}: name taken, skipped")
            continue
        seen_enums.add(name)
        out.append(f'  py::enum_<{qual}>(m, "{name}", {raw(doc)})')
        out += [f'      .value("{v}", {qual}::{v})' for v in values]
        out[-1] += ";"
    for s in structs:
        q = f"{s.namespace}::{s.name}"
        var = f"c_{s.name}"
        out.append(f'  py::class_<{q}> {var}(m, "{s.name}", {raw(s.doc + " (C++: " + q + ", " + s.header + ")")});')
        for ename, values, doc in s.enums:
            out.append(f'  py::enum_<{q}::{ename}>({var}, "{ename}", {raw(doc)})')
            out += [f'      .value("{v}", {q}::{ename}::{v})' for v in values]
            out[-1] += ";"
        out.append(f"  {var}.def(py::init<>());")
        out.append(f'  {var}.def("__copy__", [](const {q}& c) {{ return {q}(c); }});')
        out.append(f'  {var}.def("__deepcopy__", [](const {q}& c, py::dict) {{ return {q}(c); }}, py::arg("memo"));')
        how = "def_readwrite" if mode[s.name] == "rw" else "def_readonly"
        for fname, doc, _ in s.fields:
            out.append(f'  {var}.{how}("{fname}", &{q}::{fname}, {raw(doc)});')
        tup = ", ".join(f'"{f[0]}"' for f in s.fields)
        out.append(f'  {var}.attr("_fields") = py::make_tuple({tup});')
        out.append(f'  {var}.attr("_header") = "{s.header}";')
    out += ["}", "", "}  // namespace slidemap::python", ""]
    text = "\n".join(out)
    p = Path(out_path)
    if not p.exists() or p.read_text() != text:
        p.write_text(text)


if __name__ == "__main__":
    main()
