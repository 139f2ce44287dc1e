#!/usr/bin/env python3
"""A WebSocket upgrade over Python's `ssl` (an independent TLS stack), verifying the server
against a CA and presenting a client certificate when given.

Usage: tls_upgrade.py PORT CA [CERT KEY]
Prints the response head (status line and headers), or `refused: …` when the TLS handshake
or the connection fails.
"""
import base64
import os
import socket
import ssl
import sys

port, ca = int(sys.argv[1]), sys.argv[2]
ctx = ssl.create_default_context(cafile=ca)
if len(sys.argv) > 4:
    ctx.load_cert_chain(sys.argv[3], sys.argv[4])
try:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
        with ctx.wrap_socket(raw, server_hostname="127.0.0.1") as s:
            key = base64.b64encode(os.urandom(16)).decode()
            s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                       f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                       "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
            head = b""
            while b"\r\n\r\n" not in head:
                chunk = s.recv(4096)
                if not chunk:
                    break
                head += chunk
            print(head.split(b"\r\n\r\n")[0].decode() or "refused: closed")
except (ssl.SSLError, OSError) as e:
    print(f"refused: {e}")
