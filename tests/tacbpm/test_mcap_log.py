from tacbpm.logging.mcap_log import McapLogWriter, read_messages, read_run_scalars, read_scalars


def test_scalars_round_trip_and_segments(tmp_path):
    w = McapLogWriter(str(tmp_path))
    w.store_config({"a": 1}, {"b": 2})
    for it in range(3):
        w.add_scalar("Loss/value", 0.5 * it, it)
        w.flush()
    w.save_model("model_2.pt", 2)
    w.stop()
    assert read_scalars(tmp_path / "log.mcap") == {"Loss/value": {0: 0.0, 1: 0.5, 2: 1.0}}
    topics = [t for t, _ in read_messages(tmp_path / "log.mcap")]
    assert "/config" in topics and "/checkpoints" in topics
    w2 = McapLogWriter(str(tmp_path))  # a resumed run writes the next segment
    assert w2.path.name == "log.1.mcap"
    w2.add_scalar("Loss/value", 9.0, 2)
    w2.add_scalar("Loss/value", 9.5, 3)
    w2.stop()
    assert read_run_scalars(tmp_path)["Loss/value"] == {0: 0.0, 1: 0.5, 2: 9.0, 3: 9.5}


def test_unfinished_file_is_readable(tmp_path):
    w = McapLogWriter(str(tmp_path))
    for it in range(4):
        w.add_scalar("Train/mean_reward", float(it), it)
        w.flush()
    # no stop(): the footer is missing, as after SIGKILL; also cut the last bytes mid-record
    data = (tmp_path / "log.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:-7])
    assert read_scalars(tmp_path / "log.mcap")["Train/mean_reward"] == {0: 0.0, 1: 1.0, 2: 2.0, 3: 3.0}
    assert len(read_scalars(tmp_path / "cut.mcap")["Train/mean_reward"]) >= 3


def test_repack_keeps_every_record_in_fewer_bytes(tmp_path):
    from mcap.reader import make_reader

    from tacbpm.logging.mcap_log import repack

    w = McapLogWriter(str(tmp_path))
    w.store_config({"a": 1}, {"b": 2})
    for it in range(200):  # a run's per-iteration chunks
        for tag in ("Loss/value", "Loss/surrogate", "Train/mean_reward", "Perf/total_fps"):
            w.add_scalar(tag, 0.01 * it + len(tag), it)
        w.flush()
    w.save_model("model_199.pt", 199)
    w.stop()
    src, dst = tmp_path / "log.mcap", tmp_path / "packed.mcap"
    repack(src, dst)
    assert read_messages(dst) == read_messages(src)  # topics and payloads, in order

    def records(path):
        with open(path, "rb") as f:
            return [(c.topic, c.metadata, s.name, m.log_time, m.publish_time, m.sequence)
                    for s, c, m in make_reader(f).iter_messages(log_time_order=False)]  # fmt: skip

    assert records(dst) == records(src)
    assert dst.stat().st_size < 0.7 * src.stat().st_size
    cut = tmp_path / "cut.mcap"  # a log cut off by a crash: what was complete
    cut.write_bytes(src.read_bytes()[: src.stat().st_size // 2])
    assert 0 < len(read_messages(repack(cut, tmp_path / "cut2.mcap"))) == len(read_messages(cut))
