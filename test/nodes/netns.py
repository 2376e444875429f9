"""
Hosts for the tests: Linux network namespaces joined by veth pairs, each its own IP stack.

``Lan(n)`` makes ``n`` namespaces on a private /24 of 10.231.0.0/16: two are joined by one veth
pair, more by a veth pair each to a bridge in one namespace more (the switch). Each has its
loopback, its address (``addr(i)``) and a multicast route, so DDS discovers over the link as
it would between machines on one subnet. ``run(i, cmd)`` starts a process in host ``i`` (``ip
netns exec``); ``close()`` ends those processes and deletes the namespaces (their links go with
them). Where the machine does not permit namespaces (not root, no ``ip``, a container without
the capability), making one raises :class:`Unavailable` with the reason, which the tests turn
into a skip. The addresses exist only inside the namespaces.
"""

from __future__ import annotations

import os
import random
import shutil
import subprocess
from typing import Sequence

__all__ = ['Lan', 'Unavailable', 'DDS_ENV']

# DDS between the namespaces as between machines: discovery over the subnet (multicast) and
# UDP only (the hosts share this machine's /dev/shm, and Fast DDS would pick shared memory
# between participants it takes for one host's)
DDS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


class Unavailable(RuntimeError):
    """This machine cannot make network namespaces (the reason is the message)."""


def _ip(*args: str) -> None:
    done = subprocess.run(['ip', *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise Unavailable(f'ip {" ".join(args)}: {done.stderr.strip() or done.returncode}')


class Lan:
    """``n`` network namespaces on one link (see the module docstring)."""

    def __init__(self, n: int) -> None:
        if n < 2:
            raise ValueError('a LAN needs two hosts or more')
        if shutil.which('ip') is None:
            raise Unavailable('no ip command (iproute2)')
        if os.geteuid() != 0:
            raise Unavailable('network namespaces need root (CAP_SYS_ADMIN, CAP_NET_ADMIN)')
        tag = f'{os.getpid() % 10000}{random.randint(0, 99):02d}'
        self.net = random.randint(1, 254)
        self.hosts = [f'imd{tag}h{i}' for i in range(n)]
        self.switch = f'imd{tag}sw' if n > 2 else None
        self.procs: list[subprocess.Popen] = []
        self._made: list[str] = []
        try:
            self._build(tag)
        except Unavailable:
            self.close()
            raise

    def addr(self, i: int) -> str:
        """Return host ``i``'s address."""
        return f'10.231.{self.net}.{i + 1}'

    def _add(self, name: str) -> None:
        _ip('netns', 'add', name)
        self._made.append(name)
        _ip('-n', name, 'link', 'set', 'lo', 'up')

    def _build(self, tag: str) -> None:
        for h in self.hosts:
            self._add(h)
        ends = []
        if self.switch is None:
            _ip('link', 'add', f'v{tag}a', 'type', 'veth', 'peer', 'name', f'v{tag}b')
            ends = [f'v{tag}a', f'v{tag}b']
        else:
            self._add(self.switch)
            _ip('-n', self.switch, 'link', 'add', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
            _ip('-n', self.switch, 'link', 'set', 'br0', 'up')
            for i in range(len(self.hosts)):
                host_end, port = f'v{tag}{i}', f'p{tag}{i}'
                _ip('link', 'add', host_end, 'type', 'veth', 'peer', 'name', port)
                _ip('link', 'set', port, 'netns', self.switch)
                _ip('-n', self.switch, 'link', 'set', port, 'master', 'br0')
                _ip('-n', self.switch, 'link', 'set', port, 'up')
                ends.append(host_end)
        for i, (h, dev) in enumerate(zip(self.hosts, ends)):
            _ip('link', 'set', dev, 'netns', h)
            _ip('-n', h, 'addr', 'add', f'{self.addr(i)}/24', 'dev', dev)
            _ip('-n', h, 'link', 'set', dev, 'up')
            _ip('-n', h, 'route', 'add', '224.0.0.0/4', 'dev', dev)

    def run(self, i: int, cmd: Sequence[str], env: dict | None = None,
            **popen) -> subprocess.Popen:
        """Start ``cmd`` in host ``i`` with ``env`` (default: this one with :data:`DDS_ENV`)."""
        env = dict(os.environ, **DDS_ENV) if env is None else env
        proc = subprocess.Popen(['ip', 'netns', 'exec', self.hosts[i], *cmd], env=env, **popen)
        self.procs.append(proc)
        return proc

    def close(self) -> None:
        """End the processes still running, delete the namespaces."""
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()
        for name in reversed(self._made):
            subprocess.run(['ip', 'netns', 'del', name], capture_output=True)
        self._made = []

    def __enter__(self) -> 'Lan':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
