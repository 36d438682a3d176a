"""The page's controls: each parameter of the run's nodes as a GUI control fitting its type
and range (docs/design.md section 9: live ones editable, read-only ones shown disabled),
and the run's pause, single step and pace.

A change goes through the node's ``set_parameters`` service, as ``robot-2r-ros param set``
does (:class:`ParameterClient`: a hidden node on the run's domain with its own executor
and thread): the node checks it against the schema and answers; a refusal is shown on the
page with the node's reason, an accepted change is applied by the node from its next step
and recorded on ``/robot_2r/parameter_changes``. GUI callbacks only queue a request.
"""
from __future__ import annotations

import json
import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from robot_2r import config as cfg

__all__ = ['PACES', 'ParameterClient', 'add_parameter_controls', 'add_run_controls', 'add_steering', 'parse_value']

PACES = ('0.1x', '0.25x', '0.5x', '1x', '2x', '5x', '10x', 'max')


def parse_value(spec: cfg.ParamSpec, text: Any) -> Any:
    """What a control holds, as the parameter's Python value (a text field's JSON list
    for an array); ValueError with a short reason when it is not one."""
    if spec.type == 'double_array':
        try:
            value = json.loads(text) if isinstance(text, str) else list(text)
        except ValueError:
            raise ValueError(f'{spec.name}: not a list of numbers: {text!r}') from None
        if not isinstance(value, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                  for v in value):
            raise ValueError(f'{spec.name}: not a list of numbers: {text!r}')
        return [float(v) for v in value]
    if spec.type == 'double':
        return float(text)
    if spec.type == 'integer':
        return int(text)
    return text


class ParameterClient:
    """Parameter sets to the run's nodes, over their ``set_parameters`` services, from a
    thread of its own (a hidden node on ``domain_id``, as robot-2r-ros's session).

    :meth:`set` queues a request and returns; ``done(ok, reason)`` is called from the
    client's thread once the node answered (or did not within ``timeout`` s of the
    request, the wait for its services included)."""

    def __init__(self, domain_id: int, *, timeout: float = 10.0):
        self.domain_id = domain_id
        self.timeout = timeout
        self._requests: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._error: str | None = None
        self._thread = threading.Thread(target=self._main, name='view-parameters', daemon=True)
        self._thread.start()

    def set(self, node: str, name: str, value: Any, done: Callable[[bool, str], None]) -> None:
        """Queue a set of ``node``.``name`` to ``value``; ``done(ok, reason)`` follows."""
        self._requests.put((node, name, value, done))

    def close(self) -> None:
        """Stop the client's thread and leave the domain."""
        self._stop.set()
        self._thread.join(timeout=5.0)

    def _main(self) -> None:
        import rclpy
        from rclpy.parameter_client import AsyncParameterClient

        from robot_2r.nodes.base import make_executor
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=self.domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        node = rclpy.create_node(f'_robot_2r_view_{os.getpid()}', context=context, enable_rosout=False,
                                 start_parameter_services=False)
        executor = make_executor(context)
        executor.add_node(node)
        clients: dict[str, AsyncParameterClient] = {}
        pending: list = []
        try:
            while not self._stop.is_set():
                executor.spin_once(timeout_sec=0.02)
                try:
                    while True:
                        name_node, name, value, done = self._requests.get_nowait()
                        client = clients.get(name_node) or clients.setdefault(
                            name_node, AsyncParameterClient(node, '/' + name_node))
                        pending.append([client, name_node, name, value, done, time.monotonic() + self.timeout, None])
                except queue.Empty:
                    pass
                for item in list(pending):
                    if self._serve(item):
                        pending.remove(item)
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            rclpy.try_shutdown(context=context)
            context.destroy()

    def _serve(self, item: list) -> bool:
        """One pending set, ``[client, node, name, value, done, deadline, future]``: sent once
        the node's parameter services are matched (a request sent before is lost, and under
        load a process's services are found late), answered through ``done``; True once it
        is over."""
        from rclpy.parameter import Parameter
        client, name_node, name, value, done, deadline, future = item
        if future is None and client.services_are_ready():
            item[6] = future = client.set_parameters([Parameter(name, value=value)])
        if future is not None and future.done():
            exc = future.exception()
            if exc is not None:
                done(False, f'/{name_node}/set_parameters: {exc}')
            else:
                [result] = future.result().results
                done(bool(result.successful), result.reason)
            return True
        if time.monotonic() > deadline:
            what = 'no answer' if future is not None else 'the service not found'
            done(False, f'/{name_node}/set_parameters: {what} within {self.timeout:g} s')
            return True
        return False


def _control(gui, spec: cfg.ParamSpec, value: Any, editable: bool):
    """One GUI control for ``spec`` holding ``value``."""
    hint = f'{spec.description}' + ('' if spec.live else ' (read-only during a run)')
    disabled = not (editable and spec.live)
    if spec.type == 'double' and spec.live:
        low = None if spec.low is None or spec.low == -cfg.INF else spec.low
        high = None if spec.high is None or spec.high == cfg.INF else spec.high
        return gui.add_number(spec.name, float(value), min=low, max=high, step=1e-6, disabled=disabled, hint=hint)
    if spec.type == 'double_array' and spec.length == 2:
        return gui.add_vector2(spec.name, tuple(float(v) for v in value), step=1e-6, disabled=disabled, hint=hint)
    if spec.type == 'bool':
        return gui.add_checkbox(spec.name, bool(value), disabled=True, hint=hint)
    text = json.dumps(value) if not isinstance(value, str) else value
    return gui.add_text(spec.name, text, disabled=disabled, hint=hint)


def add_parameter_controls(gui, config: cfg.Config, nodes, client: ParameterClient | None,
                           notice: Callable[[str], None], *, editable: bool) -> dict:
    """A folder a node (of ``nodes`` that has parameters of its own), a control a parameter
    with the run's value; a change of an editable one is sent with ``client``, and what the
    node answered is passed to ``notice`` (one line). Returns {(node, name): control}.

    Not ``editable`` (a view-only page): no inputs at all, each folder a text of the run's
    values ({(node, None): text}). viser does not check ``disabled`` against what a client
    sends (it applies a value and shows it to every tab), so a view-only page offers
    nothing a client could send to."""
    controls = {}
    for node in nodes:
        specs = [s for s in cfg.SCHEMA.get(node, ()) if s.name not in ('use_sim_time',)]
        if not specs:
            continue
        if not editable:
            with gui.add_folder(node, expand_by_default=node == 'impedance_controller'):
                controls[(node, None)] = gui.add_markdown('  \n'.join(
                    f'{s.name} = `{json.dumps(config[node].get(s.name, s.default))}`'
                    + ('' if s.live else ' (read-only)') for s in sorted(specs, key=lambda s: not s.live)))
            continue
        with gui.add_folder(node, expand_by_default=node == 'impedance_controller'):
            for spec in sorted(specs, key=lambda s: not s.live):
                value = config[node].get(spec.name, spec.default)
                control = _control(gui, spec, value, editable)
                controls[(node, spec.name)] = control
                if editable and spec.live and client is not None:
                    control.on_update(_sender(client, node, spec, control, notice))
    return controls


def _sender(client: ParameterClient, node: str, spec: cfg.ParamSpec, control, notice):
    state = {'last': control.value}

    def on_update(_event) -> None:
        value = control.value
        if value == state['last']:
            return
        try:
            parsed = parse_value(spec, value)
        except ValueError as err:
            notice(f'❌ {node}.{spec.name} refused: {err}')
            control.value = state['last']   # every tab shows the value in effect
            return

        def done(ok: bool, reason: str) -> None:
            if ok:
                state['last'] = value
                notice(f'✅ {node}.{spec.name} = {json.dumps(parsed)} accepted: applied from the next step')
            else:
                notice(f'❌ {node}.{spec.name} = {json.dumps(parsed)} refused: {reason}')
                control.value = state['last']
        notice(f'… {node}.{spec.name}: asking /{node}')
        client.set(node, spec.name, parsed, done)
    return on_update


def add_run_controls(gui, pacer, *, editable: bool) -> dict:
    """Pause / resume, single step and the pace, driving ``pacer`` (lockstep or
    free-running alike: robot_2r.nodes.pacing); not ``editable`` (a view-only page): none,
    {} (see :func:`add_parameter_controls`)."""
    if not editable:
        return {}
    with gui.add_folder('Run', order=-1):
        pause = gui.add_button('Resume' if pacer.paused else 'Pause')
        step = gui.add_button('Step')
        initial = '1x' if pacer.pace == 1.0 else 'max' if pacer.pace == 0 else f'{pacer.pace:g}x'
        pace = gui.add_dropdown('Pace', PACES if initial in PACES else PACES + (initial,), initial_value=initial)
    controls = {'pause': pause, 'step': step, 'pace': pace}

    @pause.on_click
    def _(_event) -> None:
        if pacer.paused:
            pacer.resume()
            pause.label = 'Pause'
        else:
            pacer.pause()
            pause.label = 'Resume'

    @step.on_click
    def _(_event) -> None:
        pacer.step_once()
        pause.label = 'Resume'

    @pace.on_update
    def _(_event) -> None:
        pacer.set_pace(0.0 if pace.value == 'max' else float(pace.value.rstrip('x')))
    return controls


def add_steering(page, pacer, config: cfg.Config, nodes, *, domain_id: int, editable: bool, quiet: bool = True) -> tuple[ParameterClient | None, dict, dict]:
    """What a run's page (robot_2r.view.live in one process, robot_2r.view.remote in
    processes) steers with: the parameter client (editable only), the run controls on
    ``pacer`` and a control a parameter of ``nodes``; a view-only page says so. Unless
    ``quiet``, the page's address is printed (``robot-2r-sim: view on URL``). Returns
    (client, run controls, parameter controls)."""
    client = ParameterClient(domain_id) if editable else None
    gui = page.server.gui
    run_controls = add_run_controls(gui, pacer, editable=editable)
    if not editable:
        page.notice.content = 'view only: served beyond this machine without --view-control'

    def notice(line: str) -> None:
        page.notice.content = line
    controls = add_parameter_controls(gui, config, [n for n in nodes if n in cfg.SCHEMA], client, notice,
                                      editable=editable)
    if not quiet:
        import sys
        print(f'robot-2r-sim: view on {page.url}' + ('' if editable else ' (view only)'), file=sys.stderr, flush=True)
    return client, run_controls, controls
