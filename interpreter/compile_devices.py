"""Device statements: WRITE, READ, OPEN FILE, CLOSE FILE, and the device and program calls
that are statements (DV_CNTRL, DV4_CNTRL, SYS_CALL, ERR_TRAP_ON / ERR_TRAP_OFF, ERR_POST,
ENCODE, DECODE).

Files and sockets are reached only through the runtime's :class:`~interpreter.ports.DevicePort`
(``rt.devices``); LUNs and byte codecs are in :mod:`interpreter.lun`. A statement that would
block (accept, a READ without data yet) yields a predicate that polls the port, so only its
program waits. A device failure sets ``$FL_STS`` (files, READ, WRITE) or ``$DV_STS``
(DV_CNTRL) and raises the PDL2 error number of :mod:`interpreter.device_codes`; when the
program has trapped that number with ERR_TRAP_ON, ``$ERROR`` takes it and the program goes on
after the statement instead.
"""

from __future__ import annotations

from vrc.interpreter import ast as A
from vrc.interpreter.compile_base import (
    _err,
    _int_of,
    _is_designator,
    _run_hoists,
    _unsupported,
    type_name,
)
from vrc.interpreter.device_codes import ErrorCode, FlStatus
from vrc.interpreter.errors import PdlRuntimeError, Span
from vrc.interpreter.lun import (
    CodecError,
    Lun,
    allocate,
    binary_size,
    decode_binary,
    decode_text,
    encode_binary,
    text_of,
)
from vrc.interpreter.ports import DeviceError
from vrc.interpreter.sysvars import LUN_CRT, LUN_NULL, LUN_TP, SYSVARS
from vrc.interpreter.values import format_value

#: calls compiled here rather than as built-ins (they need the program's state or may wait)
DEVICE_CALLS = frozenset({"DV_CNTRL", "DV4_CNTRL", "SYS_CALL", "ERR_TRAP_ON", "ERR_TRAP_OFF",
                          "ERR_POST", "ENCODE", "DECODE"})

#: DV_CNTRL / DV4_CNTRL function codes the real programs use (shared/DEVICES.md)
TCP_GET, TCP_CONFIG, TCP_ACCEPT, TCP_CONNECT, TCP_DISCONNECT = 27, 28, 29, 30, 31

#: OPEN FILE ... WITH attributes vrc applies; the others listed are accepted and ignored
_FL_APPLIED = frozenset({"$FL_BINARY", "$FL_ADLMT", "$FL_SWAP"})
_FL_IGNORED = frozenset({"$FL_RDFLUSH", "$FL_PASSALL", "$FL_ECHO", "$FL_NUM_CHARS",
                         "$FL_RANDOM", "$FL_DLMT", "$FL_CNTRL"})


class DeviceFailure(PdlRuntimeError):
    """A device failure that was not trapped: carries the PDL2 error ``number``."""

    def __init__(self, message: str, span: Span, number: int):
        super().__init__(message, span)
        self.number = number


def _fail(fr, number: int, status: int, status_var: str, message: str, span: Span) -> None:
    """A failed device operation: set the status variable, record the error, then either
    continue (trapped: ``$ERROR`` := number) or raise the run-time error."""
    run = fr.run
    run.sv[status_var] = int(status)
    fr.rt.record_error(number, run.name)
    if number in run.traps:
        run.sv["$ERROR"] = int(number)
        return
    raise DeviceFailure(f"{message} (error {number}, {status_var} {status})", span, number)


def _devices(fr, what: str, span: Span):
    dev = fr.rt.devices
    if dev is None:
        raise _unsupported(f"{what} (no files or sockets in this run)", span)
    return dev


def _lun(fr, unit, span: Span) -> Lun:
    n = _int_of(unit, span)
    lun = fr.rt.luns.get(n)
    if lun is None:
        raise _err(f"logical unit {n} is not open", span)
    return lun


def _poll(fn, box: list):
    """A wait predicate: calls ``fn()`` until it gives a value (or raises DeviceError),
    which it puts in ``box``."""

    def ready() -> bool:
        try:
            value = fn()
        except DeviceError as exc:
            box.append(exc)
            return True
        if value is None or value is False:
            return False
        box.append(value)
        return True

    return ready


class DeviceMixin:
    """Compiles the statements that reach logical units (console, pendant, files, sockets)."""

    # ------------------------------------------------------------ helpers
    def _designator_kind(self, e, scope) -> str:
        """The declared type kind of a variable designator ('INTEGER', 'STRING', ...;
        'ANY' when not known statically)."""
        t = self._designator_type(e, scope)
        return t.kind if t is not None else "ANY"

    def _designator_type(self, e, scope):
        if isinstance(e, A.Paren):
            return self._designator_type(e.expr, scope)
        if isinstance(e, A.Name):
            key = e.name.upper()
            if key in scope.local_types:
                return scope.local_types[key]
            return self.cp.var_types.get(key)
        if isinstance(e, A.SysVar):
            spec = SYSVARS.get(e.name)
            from vrc.interpreter.compile_base import _Type

            return _Type(spec.type.value) if spec is not None else None
        if isinstance(e, A.Field):
            base = self._designator_type(e.base, scope)
            if base is not None and base.kind == "RECORD":
                return base.fields.get(e.name.upper())
            return None
        if isinstance(e, A.Index):
            base = self._designator_type(e.base, scope)
            if base is not None and base.kind == "ARRAY":
                return base.elem
            if base is not None and base.kind == "JOINTPOS":
                from vrc.interpreter.compile_base import _Type

                return _Type("REAL")
            return None
        return None

    def _encode_items(self, items, scope):
        """Compiled WRITE / ENCODE items: (value fn | None for NL, width fn, precision fn)."""
        out = []
        for it in items:
            if isinstance(it.expr, A.Name) and it.expr.name.upper() == "NL":
                out.append((None, None, None))
                continue
            out.append((self.expr(it.expr, scope),
                        self.expr(it.width, scope) if it.width is not None else None,
                        self.expr(it.prec, scope) if it.prec is not None else None))
        return out

    # ------------------------------------------------------------ WRITE
    def s_Write(self, s: A.Write, scope):
        lun = self.expr(s.lun, scope)
        items, hoists = self.hoisted(lambda: self._encode_items(s.items, scope))
        span = s.span

        def text(fr) -> str:
            out = []
            for val, width, prec in items:
                if val is None:
                    out.append("\n")
                    continue
                v = val(fr)
                if width is None:
                    out.append(format_value(v))
                    continue
                w = _int_of(width(fr), span)
                if prec is not None and isinstance(v, int | float) and not isinstance(v, bool):
                    out.append(f"{float(v):{w}.{_int_of(prec(fr), span)}f}")
                else:
                    out.append(f"{format_value(v):>{w}}")
            return "".join(out)

        def binary(fr, dev_lun: Lun) -> bytes:
            out = []
            for val, width, _prec in items:
                if val is None:
                    out.append(b"\n")
                    continue
                v = val(fr)
                size = _int_of(width(fr), span) if width is not None else None
                try:
                    out.append(encode_binary(v, size, dev_lun.swap))
                except CodecError as exc:
                    raise _err(f"WRITE: {exc}", span) from None
            return b"".join(out)

        def write(fr):
            unit = lun(fr)
            if unit in (LUN_CRT, LUN_TP):
                fr.rt.write(unit, text(fr))
                return
            if unit == LUN_NULL:
                return
            dev_lun = fr.rt.luns.get(unit) if type(unit) is int else None
            if dev_lun is None:
                _fail(fr, ErrorCode.WRITE, FlStatus.WRITE_FAILED, "$FL_STS",
                      f"WRITE to logical unit {format_value(unit)}, which is not open", span)
                return
            data = binary(fr, dev_lun) if dev_lun.binary else text(fr).encode("latin-1",
                                                                              "replace")
            try:
                fr.rt.devices.write(dev_lun.handle, data)  # one WRITE = one send()
            except DeviceError as exc:
                _fail(fr, ErrorCode.WRITE, exc.status, "$FL_STS",
                      f"WRITE to {dev_lun.name} failed: {exc.reason}", span)
                return
            fr.run.sv["$FL_STS"] = 0

        if hoists:  # items call user functions that may wait: evaluate them first
            def write_hoisted(fr):
                yield from _run_hoists(fr, hoists)
                write(fr)

            return True, write_hoisted
        return False, write

    # ------------------------------------------------------------ READ
    def s_Read(self, s: A.Read, scope):
        lun = self.expr(s.lun, scope)
        items = []
        for it in s.items:
            if isinstance(it.expr, A.Name) and it.expr.name.upper() == "NL":
                items.append(None)
                continue
            if not _is_designator(it.expr):
                items.append(_err("READ needs variables to read into", it.span))
                continue
            items.append((self.setter(it.expr, scope), self._designator_kind(it.expr, scope),
                          self.expr(it.width, scope) if it.width is not None else None,
                          it.span))
        span = s.span

        def read(fr):
            rt, run = fr.rt, fr.run
            unit = lun(fr)
            if unit in (LUN_CRT, LUN_TP):
                raise _unsupported("READ from the console or the pendant", span)
            dev_lun = rt.luns.get(unit) if type(unit) is int else None
            if dev_lun is None:  # closed meanwhile (a condition routine may do it)
                _fail(fr, ErrorCode.READ, FlStatus.NOT_CONNECTED, "$FL_STS",
                      f"READ from logical unit {format_value(unit)}, which is not open", span)
                return
            dev = rt.devices
            h = dev_lun.handle
            tout = run.sv["$DV_TOUT"] if dev_lun.is_socket else 0
            deadline = rt.now + tout / 1000.0 if tout else None
            number = ErrorCode.READ if dev_lun.is_socket else ErrorCode.FILE_READ
            for item in items:
                if isinstance(item, PdlRuntimeError):
                    raise item
                if item is None:  # NL in a text READ: skip the rest of the line
                    if not dev_lun.binary:
                        box = []
                        ready = _poll(lambda h=h: dev.read_until(h, b"\n", 1 << 20), box)
                        if not ready():
                            yield ready
                    continue
                setter, kind, width, ispan = item
                size = _int_of(width(fr), ispan) if width is not None else None
                box: list = []
                if dev_lun.binary:
                    try:
                        n = binary_size(kind, size)
                    except CodecError as exc:
                        raise _err(f"READ: {exc}", ispan) from None
                    def fetch(h=h, n=n):
                        return dev.read(h, n)
                else:
                    delims = dev_lun.delimiter
                    def fetch(h=h, d=delims, lim=size or 1 << 20):
                        return dev.read_until(h, d, lim)
                ready = _poll(fetch, box)
                if deadline is not None:
                    inner = ready

                    def ready(inner=inner, box=box):
                        if inner():
                            return True
                        if rt.now >= deadline:
                            box.append(TimeoutError())
                            return True
                        return False
                if not ready():
                    yield ready
                got = box[0]
                if isinstance(got, TimeoutError):
                    _fail(fr, ErrorCode.READ_TIMEOUT, FlStatus.OK, "$FL_STS",
                          f"READ from {dev_lun.name} timed out after $DV_TOUT = {tout} ms", span)
                    return
                if isinstance(got, DeviceError):
                    _fail(fr, number, got.status, "$FL_STS",
                          f"READ from {dev_lun.name} failed: {got.reason}", span)
                    return
                try:
                    if dev_lun.binary:
                        value = decode_binary(kind, got, dev_lun.swap)
                    else:
                        value = decode_text(kind, got.decode("latin-1").rstrip("\r"))
                except CodecError as exc:
                    _fail(fr, number, FlStatus.BAD_DATA, "$FL_STS", f"READ: {exc}", ispan)
                    return
                if kind == "ANY" and isinstance(value, str) and dev_lun.binary:
                    raise _err("READ into a variable of unknown type", ispan)
                setter(fr, value)
            run.sv["$FL_STS"] = 0

        return True, read

    # ------------------------------------------------------------ OPEN FILE / CLOSE FILE
    def s_OpenFile(self, s: A.OpenFile, scope):
        setter = self.setter(s.lun, scope)
        args = [self.expr(a, scope) for a in s.args]
        withs = []
        for w in s.withs:
            if isinstance(w, A.WithCond) or not isinstance(w.target, A.SysVar):
                withs.append((None, None, w.span))
                continue
            withs.append((w.target.name, self.expr(w.value, scope), w.span))
        span = s.span

        def open_file(fr):
            rt, run = fr.rt, fr.run
            dev = _devices(fr, "OPEN FILE", span)
            if not args or len(args) > 2:
                raise _err("OPEN FILE needs (device or file name, mode)", span)
            name = args[0](fr)
            mode = args[1](fr) if len(args) > 1 else "r"
            if not isinstance(name, str) or not isinstance(mode, str):
                raise _err("OPEN FILE needs STRING name and mode", span)
            opts = {}
            for wname, val, wspan in withs:
                if wname is None:
                    raise _unsupported("this WITH clause of OPEN FILE", wspan)
                if wname in _FL_APPLIED:
                    opts[wname] = val(fr)
                elif wname not in _FL_IGNORED:
                    raise _unsupported(f"OPEN FILE WITH {wname}", wspan)
            number = allocate(rt)
            if number == 0:
                _fail(fr, ErrorCode.OPEN, FlStatus.ACCESS, "$FL_STS",
                      "OPEN FILE: no free logical unit", span)
                return
            try:
                handle = dev.open(name, mode.lower())
            except DeviceError as exc:
                _fail(fr, ErrorCode.OPEN, exc.status, "$FL_STS",
                      f"OPEN FILE {name!r} ({mode!r}): {exc.reason}", span)
                return
            delim = opts.get("$FL_ADLMT")
            rt.luns[number] = Lun(
                number, handle, name, run.name.upper(),
                binary=bool(opts.get("$FL_BINARY", False)),
                delimiter=delim.encode("latin-1") if isinstance(delim, str) and delim
                else b"\n",
                swap=bool(opts.get("$FL_SWAP", False)))
            setter(fr, number)
            run.sv["$FL_STS"] = 0

        return False, open_file

    def s_CloseFile(self, s: A.CloseFile, scope):
        lun = self.expr(s.lun, scope)
        span = s.span

        def close_file(fr):
            dev_lun = _lun(fr, lun(fr), span)
            del fr.rt.luns[dev_lun.number]
            fr.rt.devices.close(dev_lun.handle)
            fr.run.sv["$FL_STS"] = 0

        return False, close_file

    # ------------------------------------------------------------ calls compiled here
    def device_call(self, s: A.CallStmt, scope):
        """``(waits, fn)`` of a call statement named in :data:`DEVICE_CALLS`."""
        key = s.name.upper()
        if key in ("DV_CNTRL", "DV4_CNTRL"):
            return True, self._dv_cntrl(s, scope)
        if key == "SYS_CALL":
            return False, self._sys_call(s, scope)
        if key in ("ERR_TRAP_ON", "ERR_TRAP_OFF"):
            codes = [self.expr(a, scope) for a in s.args]
            on, span = key == "ERR_TRAP_ON", s.span

            def trap(fr):
                nums = {_int_of(f(fr), span) for f in codes}
                if on:
                    fr.run.traps |= nums
                else:
                    fr.run.traps -= nums

            return False, trap
        if key == "ERR_POST":
            return False, self._err_post(s, scope)
        if key == "ENCODE":
            return False, self._encode(s, scope)
        return False, self._decode(s, scope)

    def _dv_cntrl(self, s: A.CallStmt, scope):
        name, span = s.name.upper(), s.span
        if len(s.args) < 2:
            err = _err(f"{name} needs a function code and a logical unit", span)

            def bad(fr):
                raise err
                yield  # pragma: no cover

            return bad
        argfns = [self.expr(a, scope) for a in s.args]
        setters = [self.setter(a, scope) if _is_designator(a) and self._is_variable(a, scope)
                   else None for a in s.args]

        def dv(fr):
            run = fr.run
            code = _int_of(argfns[0](fr), span)
            dev = _devices(fr, name, span)
            dev_lun = _lun(fr, argfns[1](fr), span)
            h = dev_lun.handle
            run.sv["$DV_STS"] = 0
            rest = argfns[2:]
            try:
                if code == TCP_GET:
                    info = dev.tcp_info(h)
                    values = (info.session, info.accept, info.connect, info.remote_port,
                              info.local_port, info.options, info.linger)
                    for k, setter in enumerate(setters[2:]):
                        if setter is not None and k < len(values):
                            setter(fr, values[k])
                elif code == TCP_CONFIG:
                    pass  # socket options (keep-alive, linger, reuse): nothing to apply here
                elif code in (TCP_ACCEPT, TCP_CONNECT):
                    vals = [f(fr) for f in rest]
                    port = next((v for v in vals if type(v) is int), None)
                    address = next((v for v in vals if isinstance(v, str)), None)
                    if port is None:
                        raise _err(f"{name}({code}, …) needs a port number", span)
                    if code == TCP_ACCEPT:
                        dev.tcp_accept(h, port, address)
                    else:
                        if address is None:
                            raise _err(f"{name}({code}, …) needs an address", span)
                        dev.tcp_connect(h, port, address)
                    box: list = []
                    ready = _poll(lambda: dev.connected(h), box)
                    if not ready():
                        yield ready
                    if isinstance(box[0], DeviceError):
                        raise box[0]
                elif code == TCP_DISCONNECT:
                    dev.tcp_disconnect(h)
                else:
                    raise _unsupported(f"{name} function {code}", span)
            except DeviceError as exc:
                _fail(fr, ErrorCode.DV_CNTRL, exc.status, "$DV_STS",
                      f"{name}({code}) on {dev_lun.name} failed: {exc.reason}", span)

        return dv

    def _sys_call(self, s: A.CallStmt, scope):
        argfns = [self.expr(a, scope) for a in s.args]
        span = s.span

        def sys_call(fr):
            rt = fr.rt
            if not argfns:
                raise _err("SYS_CALL needs a command", span)
            vals = [f(fr) for f in argfns]
            if not all(isinstance(v, str) for v in vals):
                raise _err("SYS_CALL needs STRING arguments", span)
            cmd = vals[0].strip().upper()
            arg = vals[1].strip() if len(vals) > 1 else ""
            try:
                if cmd == "ML":  # memory load: program x from UD:\...\x.cod (its .pdl)
                    dev = _devices(fr, "SYS_CALL('ML')", span)
                    file, text = dev.program_source(arg)
                    rt.load_source(text, file, span)
                elif cmd == "PG":  # program go: load if given as a file, then activate
                    prog = arg
                    if any(c in arg for c in ":\\/."):
                        dev = _devices(fr, "SYS_CALL('PG')", span)
                        file, text = dev.program_source(arg)
                        prog = rt.load_source(text, file, span)
                    rt.activate(prog, span)
                elif cmd == "PD":  # program deactivate
                    rt.deactivate(arg)
                elif cmd == "PU":  # program unload (deactivated first)
                    rt.deactivate(arg)
                    rt.compiled.pop(arg.upper(), None)
                else:
                    raise _unsupported(f"SYS_CALL command {vals[0]!r}", span)
            except DeviceError as exc:
                _fail(fr, ErrorCode.SYS_CALL, exc.status, "$FL_STS",
                      f"SYS_CALL({vals[0]!r}, {arg!r}): {exc.reason}", span)

        return sys_call

    def _err_post(self, s: A.CallStmt, scope):
        argfns = [self.expr(a, scope) for a in s.args]
        span = s.span

        def err_post(fr):
            # ERR_POST(number, text <, severity>): the error is posted (WHEN ERRORNUM and
            # ERRORCLASS see it, $ERROR takes it when trapped) and shown on the console; vrc
            # does not stop the program for it (severity semantics not emulated).
            if not argfns:
                raise _err("ERR_POST needs an error number", span)
            number = _int_of(argfns[0](fr), span)
            text = argfns[1](fr) if len(argfns) > 1 else ""
            run = fr.run
            fr.rt.record_error(number, run.name)
            if number in run.traps:
                run.sv["$ERROR"] = int(number)
            fr.rt.write(LUN_CRT, f"ERR_POST {number}: {format_value(text)}\n")

        return err_post

    def _encode(self, s: A.CallStmt, scope):
        span = s.span
        if not s.args or not _is_designator(s.args[0]):
            err = _err("ENCODE needs a STRING variable first", span)

            def bad(fr):
                raise err

            return bad
        setter = self.setter(s.args[0], scope)
        vals = [self.expr(a, scope) for a in s.args[1:]]

        def encode(fr):
            setter(fr, "".join(text_of(f(fr)) for f in vals))

        return encode

    def _decode(self, s: A.CallStmt, scope):
        span = s.span
        if not s.args:
            err = _err("DECODE needs a STRING and variables", span)

            def bad(fr):
                raise err

            return bad
        src = self.expr(s.args[0], scope)
        targets = [(self.setter(a, scope), self._designator_kind(a, scope), a.span)
                   for a in s.args[1:]]

        def decode(fr):
            text = src(fr)
            if not isinstance(text, str):
                raise _err(f"DECODE needs a STRING, not {type_name(text)}", span)
            parts = text.replace(",", " ").split()
            if targets and targets[-1][1] == "STRING" and len(targets) == 1:
                parts = [text]
            if len(parts) < len(targets):
                raise _err(f"DECODE: {len(targets)} values wanted, {len(parts)} in "
                           f"{text!r}", span)
            for (setter, kind, tspan), part in zip(targets, parts, strict=False):
                try:
                    setter(fr, decode_text(kind, part))
                except CodecError as exc:
                    raise _err(f"DECODE: {exc}", tspan) from None

        return decode
