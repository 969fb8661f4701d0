#!/usr/bin/env python3
# What one TCP send over loopback costs this machine's kernel, run by hand:
# the floor under the server's fan-out (every worker's state is one send on
# its own socket). The sender is pinned to core 0, the receiver (one process,
# epoll over every socket) to core 1, as scripts/load-bench pins server and
# generator; the sender sends 400-byte messages (a state's size) round-robin
# over CONNS sockets with TCP_NODELAY and reports its own CPU per send.
# Python's own cost per call is about 1.5 us of that (measured beside it).
#   bench/loopback_send_cost.py [SENDS] [CONNS]    (default 100000 1000)
import socket, os, sys, time, multiprocessing as mp
N=int(sys.argv[1]) if len(sys.argv) > 1 else 100000
conns=int(sys.argv[2]) if len(sys.argv) > 2 else 1000
msg=b'x'*400
def rx(port, conns):
    os.sched_setaffinity(0,{1})
    import selectors
    s=socket.socket(); s.connect(('127.0.0.1',port))
    socks=[s]+[socket.create_connection(('127.0.0.1',port)) for _ in range(conns-1)]
    sel=selectors.DefaultSelector()
    for c in socks: c.setblocking(False); sel.register(c, selectors.EVENT_READ)
    got=0; end=time.time()+30
    while got < N*400 and time.time()<end:
        for k,_ in sel.select(1):
            try: got+=len(k.fileobj.recv(1<<20))
            except BlockingIOError: pass
if __name__=='__main__':
    os.sched_setaffinity(0,{0})
    l=socket.socket(); l.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR,1); l.bind(('127.0.0.1',0)); l.listen(conns+10)
    port=l.getsockname()[1]
    p=mp.Process(target=rx,args=(port,conns)); p.start()
    cs=[l.accept()[0] for _ in range(conns)]
    for c in cs: c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY,1)
    t0=time.process_time(); w0=time.time()
    for i in range(N): cs[i%conns].send(msg)
    t1=time.process_time(); w1=time.time()
    print(f"{N} sends of 400 B over {conns} loopback sockets: {(t1-t0)/N*1e6:.1f} us CPU per send (sender core), {N/(w1-w0):.0f} sends/s")
    p.join()
