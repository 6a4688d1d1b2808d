//! Writing a bag and reading it back, the sqlite3 reader on a database with
//! rosbags' schema, and the error of every kind of bad bag.

use std::path::{Path, PathBuf};

use msgs::topics::{JointStatesTopic, Topic};
use msgs::{
    Clock, Float64MultiArray, Header, JointState, Parameter, ParameterEvent, ParameterValue,
    Recorded, RosMessage, Time, from_cdr, to_cdr_le,
};
use rosbag2::{Bag, BagError, BagMetadata, McapBagWriter, QosProfile, Storage};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rosbag2-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn joint_state(k: u32) -> JointState {
    JointState {
        header: Header::new(Time::from_nanos(i64::from(k) * 1_000_000), ""),
        name: vec!["joint1".into(), "joint2".into()],
        position: vec![f64::from(k) * 0.01, -0.5],
        velocity: vec![0.25, f64::from(k)],
        effort: vec![1.5, -2.5],
    }
}

/// A bag of 100 joint states, 100 commands, one parameter event and a clock topic
/// without messages.
fn write_sample(dir: &Path) -> BagMetadata {
    let mut w = McapBagWriter::create(dir).unwrap();
    let qos = [QosProfile::from_msgs(&JointStatesTopic::WRITER_QOS)];
    let js = w.add_topic::<JointState>("/joint_states", &qos).unwrap();
    let cmd = w
        .add_topic::<Float64MultiArray>("/effort_controller/commands", &qos)
        .unwrap();
    let ev = w
        .add_topic::<ParameterEvent>("/parameter_events", &[])
        .unwrap();
    w.add_topic::<Clock>("/clock", &qos).unwrap();
    w.set_custom_data("scenario", "test");
    for k in 0..100u32 {
        let t = 1_000_000_000 + u64::from(k) * 1_000_000;
        w.write(js, t, &joint_state(k)).unwrap();
        w.write(
            cmd,
            t + 300_000,
            &Float64MultiArray::from_data(vec![f64::from(k), 1.0]),
        )
        .unwrap();
    }
    w.write(
        ev,
        1_050_000_000,
        &ParameterEvent {
            node: "/plant_sim".into(),
            changed_parameters: vec![Parameter {
                name: "gravity_mode".into(),
                value: ParameterValue::string("space"),
            }],
            ..Default::default()
        },
    )
    .unwrap();
    w.finish().unwrap()
}

#[test]
fn mcap_bag_round_trips() {
    let root = tmp("roundtrip");
    let dir = root.join("bag");
    let meta = write_sample(&dir);
    assert_eq!(meta.message_count, 201);
    assert_eq!(meta.starting_time_ns, 1_000_000_000);
    assert_eq!(meta.duration_ns, 99_300_000);

    let bag = Bag::open(&dir).unwrap();
    assert_eq!(bag.storage(), Storage::Mcap);
    let on_disk = bag.metadata().unwrap();
    assert_eq!(on_disk, &meta, "metadata.yaml reads back as written");
    assert_eq!(
        on_disk.custom_data,
        vec![("scenario".into(), "test".into())]
    );
    let (_, js) = bag.topic("/joint_states").unwrap();
    assert_eq!(js.type_name, "sensor_msgs/msg/JointState");
    assert_eq!(js.type_hash, JointState::TYPE_HASH);
    assert_eq!(js.definition, JointState::DEFINITION);
    assert_eq!(js.message_count, 100);
    assert_eq!(js.offered_qos[0].reliability, "reliable");
    assert_eq!(js.offered_qos[0].depth, 10);
    let (_, clock) = bag.topic("/clock").unwrap();
    assert_eq!(
        clock.message_count, 0,
        "a topic without messages is still listed"
    );

    let mut states = Vec::new();
    let mut commands = Vec::new();
    let mut events = Vec::new();
    let n = bag
        .for_each_message(|m| match bag.topics()[m.topic].name.as_str() {
            "/joint_states" => {
                states.push((m.log_time_ns, from_cdr::<JointState>(m.data).unwrap()))
            }
            "/effort_controller/commands" => {
                commands.push(from_cdr::<Float64MultiArray>(m.data).unwrap())
            }
            "/parameter_events" => events.push(from_cdr::<ParameterEvent>(m.data).unwrap()),
            other => panic!("unexpected topic {other}"),
        })
        .unwrap();
    assert_eq!(n, 201);
    assert_eq!(states.len(), 100);
    for (k, (t, js)) in states.iter().enumerate() {
        assert_eq!(*t, 1_000_000_000 + k as u64 * 1_000_000);
        assert_eq!(js, &joint_state(k as u32));
    }
    assert_eq!(commands[42].data, vec![42.0, 1.0]);
    assert_eq!(
        events[0].changed_parameters[0].value.as_str(),
        Some("space")
    );

    // The same bag opened as its .mcap file alone (no metadata.yaml).
    let file = Bag::open(dir.join("bag.mcap")).unwrap();
    assert!(file.metadata().is_none());
    let (_, js) = file.topic("/joint_states").unwrap();
    assert_eq!(
        js.type_hash,
        JointState::TYPE_HASH,
        "hash from the channel metadata"
    );
    assert_eq!(
        js.offered_qos[0].reliability, "reliable",
        "QoS from the channel metadata"
    );
    assert_eq!(file.for_each_message(|_| {}).unwrap(), 201);
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn writer_refuses_an_existing_path_and_a_duplicate_topic() {
    let root = tmp("refuse");
    let err = McapBagWriter::create(&root).err().unwrap();
    assert!(err.to_string().contains("exists already"), "{err}");
    let mut w = McapBagWriter::create(root.join("b")).unwrap();
    w.add_topic::<Clock>("/clock", &[]).unwrap();
    let err = w.add_topic::<Clock>("/clock", &[]).unwrap_err();
    assert!(err.to_string().contains("added twice"), "{err}");
    std::fs::remove_dir_all(root).unwrap();
}

/// A database with the schema rosbags 0.11 writes (schema_version 4).
fn write_sqlite(path: &Path, rows: &[(i64, i64, Vec<u8>)]) {
    let conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
         CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
         CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
           serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL,
           type_description_hash TEXT NOT NULL);
         CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL,
           encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL,
           type_description_hash TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
           timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         INSERT INTO schema VALUES (4, 'rosbags');",
    )
    .unwrap();
    let qos =
        rosbag2::qos::profiles_to_string(&[QosProfile::keep_last(7, "best_effort", "volatile")]);
    conn.execute(
        "INSERT INTO topics VALUES (1, '/joint_states', 'sensor_msgs/msg/JointState', 'cdr', ?1, ?2)",
        [qos.as_str(), JointState::TYPE_HASH],
    )
    .unwrap();
    conn.execute(
        "INSERT INTO message_definitions VALUES (1, 'sensor_msgs/msg/JointState', 'ros2msg', ?1, ?2)",
        [JointState::DEFINITION, JointState::TYPE_HASH],
    )
    .unwrap();
    for (topic, ts, data) in rows {
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![topic, ts, data],
        )
        .unwrap();
    }
}

#[test]
fn sqlite3_bag_is_read_in_time_order() {
    let root = tmp("sqlite");
    let db = root.join("b_0.db3");
    // Inserted out of order: the reader returns them by timestamp.
    let rows: Vec<_> = [3u32, 1, 2]
        .iter()
        .map(|&k| (1, i64::from(k) * 10, to_cdr_le(&joint_state(k)).unwrap()))
        .collect();
    write_sqlite(&db, &rows);
    let bag = Bag::open(&root).unwrap();
    assert_eq!(bag.storage(), Storage::Sqlite3);
    let (_, t) = bag.topic("/joint_states").unwrap();
    assert_eq!(t.message_count, 3);
    assert_eq!(t.definition, JointState::DEFINITION);
    assert_eq!(t.type_hash, JointState::TYPE_HASH);
    assert_eq!(t.offered_qos[0].reliability, "best_effort");
    assert_eq!(t.offered_qos[0].depth, 7);
    let mut seen = Vec::new();
    bag.for_each_message(|m| {
        seen.push((
            m.log_time_ns,
            from_cdr::<JointState>(m.data).unwrap().position[0],
        ))
    })
    .unwrap();
    assert_eq!(seen, vec![(10, 0.01), (20, 0.02), (30, 0.03)]);

    // A message on a topic id the table does not have.
    let db2 = root.join("orphan.db3");
    write_sqlite(&db2, &[(9, 1, vec![0, 1, 0, 0])]);
    let err = Bag::open(&db2)
        .unwrap()
        .for_each_message(|_| {})
        .unwrap_err();
    assert!(matches!(err, BagError::UnknownTopic { id: 9, .. }), "{err}");
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn bad_bags_get_clear_errors() {
    let root = tmp("bad");
    let msg = |e: BagError| e.to_string();

    let err = Bag::open(root.join("nope")).unwrap_err();
    assert!(matches!(err, BagError::NotFound(_)), "{err}");

    let empty = root.join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert!(matches!(
        Bag::open(&empty).unwrap_err(),
        BagError::NotABag(_)
    ));

    let text = root.join("notes.txt");
    std::fs::write(&text, "hello").unwrap();
    assert!(matches!(
        Bag::open(&text).unwrap_err(),
        BagError::NotABag(_)
    ));

    // Truncated MCAP: the file cut in the middle (a killed recorder). The
    // messages before the cut are visited, then a clear error.
    let dir = root.join("trunc");
    write_sample(&dir);
    let file = dir.join("trunc.mcap");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let bag = Bag::open(&dir).unwrap();
    let mut visited = 0;
    let err = bag.for_each_message(|_| visited += 1).unwrap_err();
    let text = msg(err);
    assert!(
        text.contains("truncated") && text.contains("trunc.mcap"),
        "{text}"
    );
    assert!(text.contains("ends early"), "{text}");
    assert!(visited > 0 && visited < 201, "visited {visited}");
    // The same without metadata.yaml: the channels come from the records.
    std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let bag = Bag::open(&dir).unwrap();
    assert!(bag.topic("/joint_states").is_some());
    assert!(bag.for_each_message(|_| {}).is_err());

    // Corrupted MCAP: garbage over the start.
    let dir = root.join("garbage");
    write_sample(&dir);
    let file = dir.join("garbage.mcap");
    let mut bytes = std::fs::read(&file).unwrap();
    bytes[..64].fill(0xAB);
    std::fs::write(&file, &bytes).unwrap();
    let text = msg(Bag::open(&dir).unwrap_err());
    assert!(
        text.contains("garbage.mcap") && text.contains("corrupt"),
        "{text}"
    );

    // Storage file missing.
    let dir = root.join("missing");
    write_sample(&dir);
    std::fs::remove_file(dir.join("missing.mcap")).unwrap();
    assert!(matches!(
        Bag::open(&dir).unwrap_err(),
        BagError::MissingFile { .. }
    ));

    // Bad metadata.yaml.
    let dir = root.join("badmeta");
    write_sample(&dir);
    std::fs::write(
        dir.join("metadata.yaml"),
        "rosbag2_bagfile_information: [1, 2",
    )
    .unwrap();
    let text = msg(Bag::open(&dir).unwrap_err());
    assert!(text.contains("bad metadata.yaml"), "{text}");
    std::fs::write(dir.join("metadata.yaml"), "something_else: 1\n").unwrap();
    let text = msg(Bag::open(&dir).unwrap_err());
    assert!(text.contains("rosbag2_bagfile_information"), "{text}");

    // Unsupported storage and compression.
    let dir = root.join("unsupported");
    write_sample(&dir);
    let meta = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
    std::fs::write(
        dir.join("metadata.yaml"),
        meta.replace("storage_identifier: mcap", "storage_identifier: hdf5"),
    )
    .unwrap();
    let text = msg(Bag::open(&dir).unwrap_err());
    assert!(
        text.contains("hdf5") && text.contains("not supported"),
        "{text}"
    );
    std::fs::write(
        dir.join("metadata.yaml"),
        meta.replace("compression_mode: \"\"", "compression_mode: file"),
    )
    .unwrap();
    let text = msg(Bag::open(&dir).unwrap_err());
    assert!(text.contains("compressed bag"), "{text}");

    // A .db3 that is not a database, and a database without rosbag2's tables.
    let db = root.join("junk.db3");
    std::fs::write(&db, vec![7u8; 4096]).unwrap();
    let text = msg(Bag::open(&db).unwrap_err());
    assert!(
        text.contains("junk.db3") && text.contains("sqlite3"),
        "{text}"
    );
    let db = root.join("other.db3");
    rusqlite::Connection::open(&db)
        .unwrap()
        .execute_batch("CREATE TABLE t(x);")
        .unwrap();
    let text = msg(Bag::open(&db).unwrap_err());
    assert!(text.contains("not a rosbag2 database"), "{text}");
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn metadata_of_older_versions_is_read() {
    // Version 5 as `ros2 bag record` (Humble) wrote it: QoS as a YAML string
    // with rmw's integer enums, no type hash.
    let text = r#"
rosbag2_bagfile_information:
  version: 5
  storage_identifier: sqlite3
  duration:
    nanoseconds: 2000
  starting_time:
    nanoseconds_since_epoch: 1000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\n  depth: 0\n  reliability: 2\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false"
      message_count: 3
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - b_0.db3
  files:
    - path: b_0.db3
      starting_time:
        nanoseconds_since_epoch: 1000
      duration:
        nanoseconds: 2000
      message_count: 3
"#;
    let m = BagMetadata::parse(text).unwrap();
    assert_eq!(m.version, 5);
    let t = &m.topics[0];
    assert_eq!(t.type_hash, "");
    assert_eq!(t.offered_qos[0].reliability, "best_effort");
    assert_eq!(t.offered_qos[0].durability, "volatile");
    assert_eq!(t.offered_qos[0].history, "unknown");
    assert_eq!(t.offered_qos[0].liveliness, "automatic");
    // And what we write parses back identically.
    assert_eq!(
        BagMetadata::parse(&m.to_yaml_string()).unwrap().topics,
        m.topics
    );
    assert_eq!(<JointState as RosMessage>::TYPE_NAME, t.type_name);
}

/// An MCAP file as `ros2 bag record` (rosbag2_storage_mcap) writes it: zstd-compressed
/// chunks, the `rosbag2` metadata record, channel metadata with the QoS as a YAML string in
/// rmw's integer enums (Humble) and the type hash, no `metadata.yaml` next to it.
#[test]
fn zstd_mcap_as_ros2_bag_record_writes_it() {
    use std::collections::BTreeMap;
    let root = tmp("zstd");
    let path = root.join("rec_0.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .create(file)
        .unwrap();
    let schema = w
        .add_schema(
            JointState::TYPE_NAME,
            "ros2msg",
            JointState::DEFINITION.as_bytes(),
        )
        .unwrap();
    let qos = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n";
    let meta = BTreeMap::from([
        ("offered_qos_profiles".to_string(), qos.to_string()),
        (
            "topic_type_hash".to_string(),
            JointState::TYPE_HASH.to_string(),
        ),
    ]);
    let ch = w
        .add_channel(schema, "/joint_states", "cdr", &meta)
        .unwrap();
    w.write_metadata(&mcap::records::Metadata {
        name: "rosbag2".into(),
        metadata: BTreeMap::from([("serialized_metadata".into(), String::new())]),
    })
    .unwrap();
    for k in 0..500u32 {
        let data = to_cdr_le(&joint_state(k)).unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k,
                log_time: u64::from(k) * 1000,
                publish_time: u64::from(k) * 1000,
            },
            &data,
        )
        .unwrap();
    }
    w.finish().unwrap();
    drop(w);

    for bag in [Bag::open(&root).unwrap(), Bag::open(&path).unwrap()] {
        let (_, t) = bag.topic("/joint_states").unwrap();
        assert_eq!(t.type_hash, JointState::TYPE_HASH);
        assert_eq!(t.offered_qos[0].reliability, "reliable");
        assert_eq!(t.offered_qos[0].history, "unknown");
        let mut last = None;
        let n = bag
            .for_each_message(|m| last = Some(from_cdr::<JointState>(m.data).unwrap()))
            .unwrap();
        assert_eq!(n, 500);
        assert_eq!(last.unwrap(), joint_state(499));
    }
    std::fs::remove_dir_all(root).unwrap();
}
