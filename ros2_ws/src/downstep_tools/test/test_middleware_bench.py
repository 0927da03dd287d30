"""The middleware bench: a short real run delivers every message and books positive costs."""

import pytest

rclpy = pytest.importorskip('rclpy', reason='needs the ROS environment (source scripts/env.sh)')

from downstep_tools import middleware_bench  # noqa: E402
from downstep_tools.testing import lease_domain_id  # noqa: E402


def test_parse_refuses_bad_input():
    with pytest.raises(SystemExit):
        middleware_bench.parse_args(['--rate-hz', '0'])
    with pytest.raises(SystemExit):
        middleware_bench.parse_args(['--readers', '-1'])


def test_one_reader_gets_every_message(tmp_path):
    args = middleware_bench.parse_args(['--duration', '0.5', '--rate-hz', '500'])
    lease = lease_domain_id()
    try:
        r = middleware_bench.run_config('default', 1, 'state', args, tmp_path, lease.domain_id)
    finally:
        lease.release()
    assert r['delivered_min'] == 1.0, r  # reliable, keep_last 10 at 500 Hz: nothing lost
    assert r['payload_bytes'] > 1000  # a /cassie/state-sized payload
    assert 0 < r['publish_median_us'] <= r['publish_p99_us']
    assert r['publisher_cpu_per_msg_us'] > 0 and r['reader_cpu_per_msg_us'] > 0
    text = middleware_bench.table([r])
    assert 'default' in text and '100.0 %' in text
