#!/usr/bin/env python3
# What one TCP send costs this machine's kernel, run by hand: the floor under
# the server's fan-out (every worker's state is one send on its own socket).
# The sender is pinned to core 0, the receiver (one process, epoll over every
# socket) to core 1, as scripts/load-bench pins server and generator; the
# sender sends 400-byte messages (a state's size) round-robin over CONNS
# sockets with TCP_NODELAY and reports its own CPU per send. Python's own cost
# per call is about 1.5 us of that (measured beside it).
#   bench/loopback_send_cost.py [SENDS] [CONNS] [--netns]   (default 100000 1000)
# --netns (root, iproute2): the receiver in a network namespace of its own, over
# a veth pair with receive packet steering (each side's input on its own core),
# as LOAD_BENCH_NETNS=1 runs scripts/load-bench; without it, loopback.
import os, subprocess, sys, time, socket

args = [a for a in sys.argv[1:] if a != '--netns']
netns = '--netns' in sys.argv[1:]
N = int(args[0]) if len(args) > 0 else 100000
conns = int(args[1]) if len(args) > 1 else 1000
msg = b'x' * 400

RECEIVER = r'''
import os, selectors, socket, sys, time
os.sched_setaffinity(0, {1})
host, port, conns, total = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
socks = [socket.create_connection((host, port)) for _ in range(conns)]
sel = selectors.DefaultSelector()
for c in socks:
    c.setblocking(False)
    sel.register(c, selectors.EVENT_READ)
got, end = 0, time.time() + 30
while got < total and time.time() < end:
    for k, _ in sel.select(1):
        try:
            got += len(k.fileobj.recv(1 << 20))
        except BlockingIOError:
            pass
'''

def ip(*a):
    subprocess.run(['ip', *a], check=True)

ns, veth, host = f'crowddrone-send-{os.getpid()}', f'cds{os.getpid()}', '127.0.0.1'
try:
    if netns:
        ip('netns', 'add', ns)
        ip('link', 'add', veth + 's', 'type', 'veth', 'peer', 'name', veth + 'c')
        ip('link', 'set', veth + 'c', 'netns', ns)
        ip('addr', 'add', '10.214.0.1/24', 'dev', veth + 's')
        ip('link', 'set', veth + 's', 'up')
        ip('netns', 'exec', ns, 'ip', 'addr', 'add', '10.214.0.2/24', 'dev', veth + 'c')
        ip('netns', 'exec', ns, 'ip', 'link', 'set', veth + 'c', 'up')
        with open(f'/sys/class/net/{veth}s/queues/rx-0/rps_cpus', 'w') as f:
            f.write('1')
        subprocess.run(['ip', 'netns', 'exec', ns, 'sh', '-c',
                        f'echo 2 > /sys/class/net/{veth}c/queues/rx-0/rps_cpus'], check=True)
        host = '10.214.0.1'
    os.sched_setaffinity(0, {0})
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind((host, 0))
    listener.listen(conns + 10)
    port = listener.getsockname()[1]
    cmd = (['ip', 'netns', 'exec', ns] if netns else []) + [
        sys.executable, '-c', RECEIVER, host, str(port), str(conns), str(N * len(msg))]
    receiver = subprocess.Popen(cmd)
    cs = [listener.accept()[0] for _ in range(conns)]
    for c in cs:
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    t0, w0 = time.process_time(), time.time()
    for i in range(N):
        cs[i % conns].send(msg)
    t1, w1 = time.process_time(), time.time()
    where = 'a veth pair to another network namespace' if netns else 'loopback'
    print(f"{N} sends of 400 B over {conns} sockets on {where}: "
          f"{(t1 - t0) / N * 1e6:.1f} us CPU per send (sender core), {N / (w1 - w0):.0f} sends/s")
    receiver.wait()
finally:
    if netns:
        subprocess.run(['ip', 'link', 'del', veth + 's'], stderr=subprocess.DEVNULL)
        subprocess.run(['ip', 'netns', 'del', ns], stderr=subprocess.DEVNULL)
