//! Tests of `ros_conventions::args`: the rcl command-line conventions (`--ros-args`, `-p`,
//! `--params-file`, `-r`), rcl's value typing, parameter-file node keys and wildcards, the
//! precedence rules, name resolution and remapping, and every error path.
//!
//! The expected values follow rcl / rclcpp (Jazzy/Kilted): `rcl/src/rcl/arguments.c`,
//! `rcl_yaml_param_parser/src/parse.c` (`get_value`), `rclcpp/src/rclcpp/parameter_map.cpp`.

use std::path::PathBuf;

use ros_conventions::args::{ArgsError, RosArgs};
use ros_conventions::params::Value;

/// `node_bin ARGS...` for a node whose code names it `talker` in the root namespace.
fn parse(args: &[&str]) -> Result<RosArgs, ArgsError> {
    parse_as(args, "talker", "/")
}

fn parse_as(args: &[&str], name: &str, ns: &str) -> Result<RosArgs, ArgsError> {
    let argv: Vec<String> = std::iter::once("node_bin")
        .chain(args.iter().copied())
        .map(String::from)
        .collect();
    RosArgs::parse(&argv, name, ns)
}

fn ok(args: &[&str]) -> RosArgs {
    parse(args).unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// The value `-p x:=<text>` gives.
fn value_of(text: &str) -> Value {
    let rule = format!("x:={text}");
    ok(&["--ros-args", "-p", &rule])
        .param("x")
        .cloned()
        .unwrap()
}

/// A file in a per-process temporary directory.
fn write_file(name: &str, content: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ros_node_args_tests_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, content).unwrap();
    path
}

fn path_str(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

// ----- sections and node arguments --------------------------------------------------------------

#[test]
fn node_args_outside_sections_are_untouched_and_in_order() {
    let a = ok(&[
        "--foo",
        "bar",
        "--ros-args",
        "-p",
        "a:=1",
        "--",
        "--baz",
        "--",
        "x:=y",
    ]);
    // The `--` that closes the section is consumed; a later `--` and a `x:=y` outside a
    // section are the node's own.
    assert_eq!(
        a.node_args,
        ["node_bin", "--foo", "bar", "--baz", "--", "x:=y"]
    );
    assert_eq!(a.param("a"), Some(&Value::Integer(1)));
}

#[test]
fn no_ros_args_means_everything_is_a_node_arg() {
    let a = ok(&["-p", "a:=1", "-r", "x:=y"]);
    assert_eq!(a.node_args, ["node_bin", "-p", "a:=1", "-r", "x:=y"]);
    assert!(a.params.is_empty());
    assert!(a.remaps.is_empty());
}

#[test]
fn several_sections_and_a_section_running_to_the_end() {
    let a = ok(&[
        "--ros-args",
        "-p",
        "a:=1",
        "--",
        "mid",
        "--ros-args",
        "-p",
        "b:=2",
        "--ros-args",
        "-p",
        "c:=3",
    ]);
    assert_eq!(a.node_args, ["node_bin", "mid"]);
    assert_eq!(a.param("a"), Some(&Value::Integer(1)));
    assert_eq!(a.param("b"), Some(&Value::Integer(2)));
    assert_eq!(a.param("c"), Some(&Value::Integer(3)));
}

#[test]
fn program_name_is_never_parsed() {
    let argv: Vec<String> = vec!["--ros-args".into(), "-p".into()];
    // argv[0] is the program, even if it looks like a flag; the `-p` is then a node argument.
    let a = RosArgs::parse(&argv, "talker", "/").unwrap();
    assert_eq!(a.node_args, ["--ros-args", "-p"]);
}

#[test]
fn ignored_ros_args_are_accepted_and_recorded() {
    let a = ok(&[
        "--ros-args",
        "--log-level",
        "debug",
        "--log-level",
        "talker:=warn",
        "--enclave",
        "/arm",
        "-e",
        "/e2",
        "--log-config-file",
        "log.cfg",
        "--log-file-name",
        "pre",
        "--disable-rosout-logs",
        "--enable-stdout-logs",
        "--disable-external-lib-logs",
        "-p",
        "a:=1",
    ]);
    assert_eq!(
        a.ignored,
        [
            "--log-level",
            "debug",
            "--log-level",
            "talker:=warn",
            "--enclave",
            "/arm",
            "-e",
            "/e2",
            "--log-config-file",
            "log.cfg",
            "--log-file-name",
            "pre",
            "--disable-rosout-logs",
            "--enable-stdout-logs",
            "--disable-external-lib-logs",
        ]
    );
    assert_eq!(a.param("a"), Some(&Value::Integer(1)));
    assert_eq!(a.node_args, ["node_bin"]);
}

// ----- value typing (rcl's get_value) ------------------------------------------------------------

#[test]
fn scalars_are_typed_as_rcl_types_them() {
    assert_eq!(value_of("true"), Value::Boolean(true));
    assert_eq!(value_of("False"), Value::Boolean(false));
    assert_eq!(value_of("yes"), Value::Boolean(true));
    assert_eq!(value_of("off"), Value::Boolean(false));
    assert_eq!(value_of("y"), Value::Boolean(true));
    assert_eq!(value_of("3"), Value::Integer(3));
    assert_eq!(value_of("-7"), Value::Integer(-7));
    assert_eq!(value_of("+4"), Value::Integer(4));
    assert_eq!(value_of("3.0"), Value::Double(3.0));
    assert_eq!(value_of("2.5"), Value::Double(2.5));
    assert_eq!(value_of("1e-3"), Value::Double(1e-3));
    assert_eq!(value_of(".5"), Value::Double(0.5));
    assert_eq!(value_of("'text'"), Value::String("text".into()));
    assert_eq!(value_of("\"true\""), Value::String("true".into()));
    assert_eq!(value_of("'3'"), Value::String("3".into()));
    assert_eq!(value_of("!!str 3"), Value::String("3".into()));
    assert_eq!(value_of("hello"), Value::String("hello".into()));
    assert_eq!(value_of("''"), Value::String(String::new()));
    assert_eq!(value_of("~"), Value::String("~".into()));
    assert_eq!(value_of("null"), Value::String("null".into()));
}

#[test]
fn integers_follow_strtoll_base_0_and_its_range() {
    assert_eq!(value_of("0x1F"), Value::Integer(31));
    assert_eq!(value_of("017"), Value::Integer(15));
    assert_eq!(value_of("0"), Value::Integer(0));
    assert_eq!(value_of("-9223372036854775808"), Value::Integer(i64::MIN));
    // Not octal, so strtoll stops at `8`; strtod then reads it whole.
    assert_eq!(value_of("08"), Value::Double(8.0));
    // Out of i64 range: strtoll's ERANGE, then strtod.
    assert_eq!(value_of("99999999999999999999"), Value::Double(1e20));
    assert_eq!(value_of("1_000"), Value::String("1_000".into()));
}

#[test]
fn special_doubles() {
    assert_eq!(value_of(".inf"), Value::Double(f64::INFINITY));
    assert_eq!(value_of("-.inf"), Value::Double(f64::NEG_INFINITY));
    assert_eq!(value_of("inf"), Value::Double(f64::INFINITY));
    match value_of(".nan") {
        Value::Double(d) => assert!(d.is_nan()),
        other => panic!("{other:?}"),
    }
    // strtod's range errors leave a string, as in rcl.
    assert_eq!(value_of("1e999"), Value::String("1e999".into()));
    assert_eq!(value_of("1e-999"), Value::String("1e-999".into()));
}

#[test]
fn arrays_of_each_type() {
    assert_eq!(value_of("[1.0, 2.0]"), Value::DoubleArray(vec![1.0, 2.0]));
    assert_eq!(value_of("[1, 2, 3]"), Value::IntegerArray(vec![1, 2, 3]));
    assert_eq!(
        value_of("[a, b]"),
        Value::StringArray(vec!["a".into(), "b".into()])
    );
    assert_eq!(
        value_of("['1', '2']"),
        Value::StringArray(vec!["1".into(), "2".into()])
    );
    assert_eq!(
        value_of("[true, no]"),
        Value::BooleanArray(vec![true, false])
    );
}

#[test]
fn mixed_empty_and_nested_arrays_are_errors() {
    for (text, needle) in [
        ("[1.0, 2]", "mixes double and integer"),
        ("[1, 2.0]", "mixes integer and double"),
        ("[a, 1]", "mixes string and integer"),
        ("[]", "empty array"),
        ("[[1.0]]", "must be scalars"),
        ("{a: 1}", "mapping"),
        ("", "no value"),
        ("[1, 2", "bad YAML"),
    ] {
        let rule = format!("x:={text}");
        match parse(&["--ros-args", "-p", &rule]) {
            Err(ArgsError::InvalidParamRule { rule: r, reason }) => {
                assert_eq!(r, rule);
                assert!(reason.contains(needle), "{text}: {reason}");
            }
            other => panic!("{text}: {other:?}"),
        }
    }
}

#[test]
fn param_long_form_nested_names_and_last_wins() {
    let a = ok(&[
        "--ros-args",
        "--param",
        "fuzzy.width:=2.0",
        "-p",
        "gain:=1",
        "-p",
        "gain:=2",
    ]);
    assert_eq!(a.param("fuzzy.width"), Some(&Value::Double(2.0)));
    assert_eq!(a.param("gain"), Some(&Value::Integer(2)));
    assert_eq!(a.effective_params().len(), 2);
    assert_eq!(a.param("missing"), None);
}

#[test]
fn value_may_contain_colon_equals() {
    let a = ok(&["--ros-args", "-p", "url:='a:=b'"]);
    assert_eq!(a.param("url"), Some(&Value::String("a:=b".into())));
}

// ----- node-targeted parameters ------------------------------------------------------------------

#[test]
fn node_targeted_param_applies_only_to_that_node() {
    let a = ok(&["--ros-args", "-p", "talker:x:=1", "-p", "listener:y:=2"]);
    assert_eq!(a.param("x"), Some(&Value::Integer(1)));
    assert_eq!(a.param("y"), None);
}

#[test]
fn node_targeted_param_matches_the_root_namespace_only_as_rcl() {
    // rcl stores `-p talker:x:=1` under the key `talker`, which rclcpp reads as `/talker`.
    let a = parse_as(&["--ros-args", "-p", "talker:x:=1"], "talker", "/arm").unwrap();
    assert_eq!(a.fully_qualified_node_name(), "/arm/talker");
    assert_eq!(a.param("x"), None);
}

#[test]
fn node_targeted_param_uses_the_remapped_name() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "__node:=speaker",
        "-p",
        "speaker:x:=1",
        "-p",
        "talker:y:=2",
    ]);
    assert_eq!(a.param("x"), Some(&Value::Integer(1)));
    assert_eq!(a.param("y"), None);
}

// ----- parameter files ---------------------------------------------------------------------------

#[test]
fn file_keys_wildcards_and_nested_params() {
    let f = write_file(
        "keys.yaml",
        r#"
/**:
  ros__parameters:
    all: 1
/arm/talker:
  ros__parameters:
    fq: 2
    fuzzy:
      width: 2.0
      shape:
        kind: gauss
/**/talker:
  ros__parameters:
    any_ns: 3
/*/talker:
  ros__parameters:
    one_level: 4
/arm/*:
  ros__parameters:
    in_arm: 5
talker:
  ros__parameters:
    plain: 6
/other/talker:
  ros__parameters:
    other: 7
/*/*/talker:
  ros__parameters:
    two_levels: 8
/arm/listener:
  ros__parameters:
    listener: 9
"#,
    );
    let a = parse_as(
        &["--ros-args", "--params-file", path_str(&f)],
        "talker",
        "/arm",
    )
    .unwrap();
    let p = a.effective_params();
    assert_eq!(p.get("all"), Some(&Value::Integer(1)));
    assert_eq!(p.get("fq"), Some(&Value::Integer(2)));
    assert_eq!(p.get("fuzzy.width"), Some(&Value::Double(2.0)));
    assert_eq!(
        p.get("fuzzy.shape.kind"),
        Some(&Value::String("gauss".into()))
    );
    assert_eq!(p.get("any_ns"), Some(&Value::Integer(3)));
    assert_eq!(p.get("one_level"), Some(&Value::Integer(4)));
    assert_eq!(p.get("in_arm"), Some(&Value::Integer(5)));
    // A plain key is `/talker`: root namespace only.
    assert_eq!(p.get("plain"), None);
    assert_eq!(p.get("other"), None);
    assert_eq!(p.get("two_levels"), None);
    assert_eq!(p.get("listener"), None);
    assert_eq!(p.len(), 7);
    assert_eq!(a.params_files, [f]);
}

#[test]
fn wildcards_against_root_and_deep_namespaces() {
    let f = write_file(
        "deep.yaml",
        "/**/talker:\n  ros__parameters:\n    any: 1\n/*:\n  ros__parameters:\n    root_only: 2\ntalker:\n  ros__parameters:\n    plain: 3\n",
    );
    let root = parse_as(&["--ros-args", "--params-file", path_str(&f)], "talker", "").unwrap();
    assert_eq!(
        root.param("any"),
        Some(&Value::Integer(1)),
        "`**` matches zero segments"
    );
    assert_eq!(root.param("root_only"), Some(&Value::Integer(2)));
    assert_eq!(root.param("plain"), Some(&Value::Integer(3)));
    let deep = parse_as(
        &["--ros-args", "--params-file", path_str(&f)],
        "talker",
        "/a/b/c",
    )
    .unwrap();
    assert_eq!(deep.param("any"), Some(&Value::Integer(1)));
    assert_eq!(deep.param("root_only"), None);
    assert_eq!(deep.param("plain"), None);
}

#[test]
fn nested_node_keys_form_the_node_name() {
    let f = write_file(
        "nested_keys.yaml",
        "arm:\n  talker:\n    ros__parameters:\n      dt: 0.001\n  listener:\n    ros__parameters:\n      dt: 0.5\n",
    );
    let a = parse_as(
        &["--ros-args", "--params-file", path_str(&f)],
        "talker",
        "/arm",
    )
    .unwrap();
    assert_eq!(a.params, [("dt".to_string(), Value::Double(0.001))]);
}

#[test]
fn file_value_types_and_block_sequences() {
    let f = write_file(
        "types.yaml",
        "/**:\n  ros__parameters:\n    b: true\n    i: 3\n    d: 3.0\n    s: 'text'\n    da: [1.0, 2.0]\n    sa:\n      - a\n      - b\n    ia: [1, 2]\n    ba: [false]\n",
    );
    let a = ok(&["--ros-args", "--params-file", path_str(&f)]);
    let p = a.effective_params();
    assert_eq!(p["b"], Value::Boolean(true));
    assert_eq!(p["i"], Value::Integer(3));
    assert_eq!(p["d"], Value::Double(3.0));
    assert_eq!(p["s"], Value::String("text".into()));
    assert_eq!(p["da"], Value::DoubleArray(vec![1.0, 2.0]));
    assert_eq!(p["sa"], Value::StringArray(vec!["a".into(), "b".into()]));
    assert_eq!(p["ia"], Value::IntegerArray(vec![1, 2]));
    assert_eq!(p["ba"], Value::BooleanArray(vec![false]));
}

#[test]
fn empty_file_gives_no_params() {
    let f = write_file("empty.yaml", "# nothing here\n");
    let a = ok(&["--ros-args", "--params-file", path_str(&f)]);
    assert!(a.params.is_empty());
}

#[test]
fn file_keys_match_the_final_name_after_node_and_ns_remaps() {
    let f = write_file(
        "remapped.yaml",
        "/arm/controller:\n  ros__parameters:\n    new: 1\n/talker:\n  ros__parameters:\n    old: 2\n",
    );
    let a = ok(&[
        "--ros-args",
        "--params-file",
        path_str(&f),
        "-r",
        "__node:=controller",
        "-r",
        "__ns:=/arm",
    ]);
    assert_eq!(a.fully_qualified_node_name(), "/arm/controller");
    assert_eq!(a.param("new"), Some(&Value::Integer(1)));
    assert_eq!(a.param("old"), None);
}

// ----- precedence ---------------------------------------------------------------------------------

#[test]
fn later_file_wins_within_the_same_key() {
    let f1 = write_file("p1.yaml", "/**:\n  ros__parameters:\n    x: 1\n    y: 1\n");
    let f2 = write_file("p2.yaml", "/**:\n  ros__parameters:\n    x: 2\n");
    let a = ok(&[
        "--ros-args",
        "--params-file",
        path_str(&f1),
        "--params-file",
        path_str(&f2),
    ]);
    assert_eq!(a.param("x"), Some(&Value::Integer(2)));
    assert_eq!(a.param("y"), Some(&Value::Integer(1)));
    let b = ok(&[
        "--ros-args",
        "--params-file",
        path_str(&f2),
        "--params-file",
        path_str(&f1),
    ]);
    assert_eq!(b.param("x"), Some(&Value::Integer(1)));
}

#[test]
fn p_and_files_share_one_table_in_command_line_order() {
    let f = write_file("shared.yaml", "/**:\n  ros__parameters:\n    x: 1\n");
    let p_after = ok(&["--ros-args", "--params-file", path_str(&f), "-p", "x:=2"]);
    assert_eq!(p_after.param("x"), Some(&Value::Integer(2)));
    // rcl: the file, parsed later into the same `/**` entry, replaces the earlier `-p`.
    let p_before = ok(&["--ros-args", "-p", "x:=2", "--params-file", path_str(&f)]);
    assert_eq!(p_before.param("x"), Some(&Value::Integer(1)));
}

#[test]
fn entries_apply_in_creation_order_so_a_node_key_beats_a_later_global_p() {
    let f = write_file(
        "order.yaml",
        "/**:\n  ros__parameters:\n    x: 1\n/talker:\n  ros__parameters:\n    x: 5\n",
    );
    let a = ok(&["--ros-args", "--params-file", path_str(&f), "-p", "x:=2"]);
    // `-p x:=2` updates the `/**` entry, created before `/talker`, which is applied last.
    assert_eq!(a.param("x"), Some(&Value::Integer(5)));
    assert_eq!(
        a.params,
        [
            ("x".to_string(), Value::Integer(2)),
            ("x".to_string(), Value::Integer(5))
        ]
    );
    // A node-targeted `-p` goes into the `talker` entry, created after both: it wins.
    let b = ok(&[
        "--ros-args",
        "--params-file",
        path_str(&f),
        "-p",
        "talker:x:=7",
    ]);
    assert_eq!(b.param("x"), Some(&Value::Integer(7)));
}

// ----- node name, namespace, remapping --------------------------------------------------------

#[test]
fn node_and_namespace_remaps() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "__node:=speaker",
        "-r",
        "__ns:=/arm/left",
    ]);
    assert_eq!(a.node_name.as_deref(), Some("speaker"));
    assert_eq!(a.namespace.as_deref(), Some("/arm/left"));
    assert_eq!(a.effective_node_name(), "speaker");
    assert_eq!(a.effective_namespace(), "/arm/left");
    assert_eq!(a.fully_qualified_node_name(), "/arm/left/speaker");
    let b = ok(&["--ros-args", "--remap", "__name:=other"]);
    assert_eq!(b.fully_qualified_node_name(), "/other");
}

#[test]
fn defaults_stand_without_remaps_and_namespaces_are_normalized() {
    let a = ok(&[]);
    assert_eq!(a.node_name, None);
    assert_eq!(a.namespace, None);
    assert_eq!(a.fully_qualified_node_name(), "/talker");
    let b = parse_as(&[], "talker", "arm").unwrap();
    assert_eq!(b.effective_namespace(), "/arm");
    assert_eq!(b.fully_qualified_node_name(), "/arm/talker");
    let c = parse_as(&[], "talker", "").unwrap();
    assert_eq!(c.effective_namespace(), "/");
}

#[test]
fn first_applicable_node_rule_wins_and_prefixes_use_the_original_name() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "listener:__node:=nope",
        "-r",
        "talker:__node:=first",
        "-r",
        "__node:=second",
        "-r",
        "first:__ns:=/not_applied",
        "-r",
        "talker:__ns:=/ns",
    ]);
    assert_eq!(a.fully_qualified_node_name(), "/ns/first");
}

#[test]
fn relative_absolute_and_private_topic_remaps() {
    let a = parse_as(
        &[
            "--ros-args",
            "-r",
            "cmd:=torque",
            "-r",
            "/abs/in:=out",
            "-r",
            "~/state:=/plant/state",
            "-r",
            "~:=/priv",
        ],
        "ctrl",
        "/arm",
    )
    .unwrap();
    // Relative names resolve against the namespace, on both sides of the rule.
    assert_eq!(a.remap_topic("cmd"), "/arm/torque");
    assert_eq!(a.remap_topic("/arm/cmd"), "/arm/torque");
    assert_eq!(a.remap_topic("/abs/in"), "/arm/out");
    assert_eq!(a.remap_topic("~/state"), "/plant/state");
    assert_eq!(a.remap_topic("/arm/ctrl/state"), "/plant/state");
    assert_eq!(a.remap_topic("~"), "/priv");
    // Not remapped: only expanded.
    assert_eq!(a.remap_topic("other"), "/arm/other");
    assert_eq!(a.remap_topic("~/other"), "/arm/ctrl/other");
    assert_eq!(a.remap_topic("/x"), "/x");
    assert_eq!(a.expand_name("{node}/diag"), "/arm/ctrl/diag");
    assert_eq!(a.expand_name("{ns}/diag"), "/arm/diag");
}

#[test]
fn relative_remaps_follow_the_remapped_namespace_and_private_names_the_remapped_node() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "__ns:=/left",
        "-r",
        "__node:=ctl",
        "-r",
        "~/out:=result",
    ]);
    assert_eq!(a.remap_topic("~/out"), "/left/result");
    assert_eq!(a.expand_name("~/x"), "/left/ctl/x");
    assert_eq!(a.remap_topic("in"), "/left/in");
}

#[test]
fn first_matching_topic_rule_wins() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "chatter:=first",
        "-r",
        "chatter:=second",
    ]);
    assert_eq!(a.remap_topic("chatter"), "/first");
    assert_eq!(
        a.remaps,
        [
            ("chatter".to_string(), "first".to_string()),
            ("chatter".to_string(), "second".to_string())
        ]
    );
}

#[test]
fn node_targeted_topic_remaps_compare_with_the_final_name() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "talker:chatter:=old_name_rule",
        "-r",
        "__node:=speaker",
        "-r",
        "speaker:chatter:=new_name_rule",
    ]);
    assert_eq!(a.remap_topic("chatter"), "/new_name_rule");
    assert_eq!(
        a.remaps,
        [("chatter".to_string(), "new_name_rule".to_string())]
    );
    let b = ok(&["--ros-args", "-r", "listener:chatter:=x"]);
    assert_eq!(b.remap_topic("chatter"), "/chatter");
    assert!(b.remaps.is_empty());
}

#[test]
fn topic_and_service_schemes() {
    let a = ok(&[
        "--ros-args",
        "-r",
        "rostopic://name:=topic_only",
        "-r",
        "rosservice://name:=service_only",
    ]);
    assert_eq!(a.remap_topic("name"), "/topic_only");
    assert_eq!(a.remap_service("name"), "/service_only");
    let b = ok(&[
        "--ros-args",
        "-r",
        "talker:rosservice://srv:=s2",
        "-r",
        "srv:=both",
    ]);
    assert_eq!(b.remap_service("srv"), "/s2");
    assert_eq!(b.remap_topic("srv"), "/both");
}

// ----- conversions ---------------------------------------------------------------------------------

// ----- errors ---------------------------------------------------------------------------------------

#[test]
fn unknown_ros_args_are_all_named() {
    match parse(&[
        "--ros-args",
        "--foo",
        "-p",
        "a:=1",
        "bare:=rule",
        "--",
        "--not-ros",
    ]) {
        Err(e @ ArgsError::UnknownRosArgs { .. }) => {
            let ArgsError::UnknownRosArgs { args } = &e else {
                unreachable!()
            };
            assert_eq!(args, &["--foo", "bare:=rule"]);
            let msg = e.to_string();
            assert!(
                msg.contains("`--foo`") && msg.contains("`bare:=rule`"),
                "{msg}"
            );
            assert!(!msg.contains("--not-ros"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn trailing_flags_without_values() {
    for flag in [
        "-p",
        "--param",
        "-r",
        "--remap",
        "--params-file",
        "--log-level",
        "--enclave",
        "-e",
    ] {
        match parse(&["--ros-args", flag]) {
            Err(e @ ArgsError::MissingValue { .. }) => {
                let ArgsError::MissingValue { flag: f, .. } = &e else {
                    unreachable!()
                };
                assert_eq!(f, flag);
                assert!(e.to_string().contains(flag));
            }
            other => panic!("{flag}: {other:?}"),
        }
    }
}

#[test]
fn invalid_remap_rules() {
    for (rule, needle) in [
        ("chatter", "missing `:=`"),
        ("chatter:=", "empty replacement"),
        ("__ns:=relative", "absolute"),
        ("__ns:=/trailing/", "must not end"),
        ("__node:=has/slash", "character `/`"),
        ("__node:=9lives", "digit"),
        ("/a/*:=b", "wildcards"),
        ("a//b:=c", "empty segment"),
        ("a:=b c", "character ` `"),
        ("~x:=y", "`~` must be followed by `/`"),
        ("{foo}/a:=b", "unknown substitution"),
        ("bad-node:a:=b", "node prefix"),
        ("rostopic://__node:=x", "scheme"),
    ] {
        match parse(&["--ros-args", "-r", rule]) {
            Err(ArgsError::InvalidRemapRule { rule: r, reason }) => {
                assert_eq!(r, rule);
                assert!(reason.contains(needle), "{rule}: {reason}");
            }
            other => panic!("{rule}: {other:?}"),
        }
    }
}

#[test]
fn invalid_param_rules() {
    for (rule, needle) in [
        ("novalue", "missing `:=`"),
        (":=1", "empty parameter name"),
        ("a..b:=1", "empty `.` segment"),
        ("a-b:=1", "character `-`"),
        ("/ns/talker:x:=1", "node prefix"),
    ] {
        match parse(&["--ros-args", "-p", rule]) {
            Err(e @ ArgsError::InvalidParamRule { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains(rule) && msg.contains(needle), "{rule}: {msg}");
            }
            other => panic!("{rule}: {other:?}"),
        }
    }
}

#[test]
fn missing_params_file_names_its_path() {
    let missing = std::env::temp_dir().join("ros_node_args_tests_no_such_dir/none.yaml");
    match parse(&["--ros-args", "--params-file", path_str(&missing)]) {
        Err(e @ ArgsError::ParamFileRead { .. }) => {
            let ArgsError::ParamFileRead { path, source } = &e else {
                unreachable!()
            };
            assert_eq!(path, &missing);
            assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
            assert!(e.to_string().contains(path_str(&missing)), "{e}");
        }
        other => panic!("{other:?}"),
    }
}

/// Parse a file with `content` and return the `ParamFile` error fields.
fn file_error(name: &str, content: &str) -> (PathBuf, usize, String, String, String) {
    let f = write_file(name, content);
    match parse(&["--ros-args", "--params-file", path_str(&f)]) {
        Err(e @ ArgsError::ParamFile { .. }) => {
            let msg = e.to_string();
            let ArgsError::ParamFile {
                path,
                line,
                text,
                reason,
            } = e
            else {
                unreachable!()
            };
            assert_eq!(path, f);
            assert!(
                msg.contains(path_str(&f)) && msg.contains(&format!("line {line}")),
                "{msg}"
            );
            (path, line, text, reason, msg)
        }
        other => panic!("{name}: {other:?}"),
    }
}

#[test]
fn bad_yaml_syntax_reports_file_and_line() {
    let (_, line, text, reason, _) = file_error(
        "syntax.yaml",
        "/**:\n  ros__parameters:\n    a: [1, 2\n    b: 3\n",
    );
    assert!(reason.contains("YAML syntax error"), "{reason}");
    assert!((3..=5).contains(&line), "line {line}");
    assert!(!text.is_empty());
    let (_, line, text, _, _) = file_error(
        "tab.yaml",
        "/**:\n  ros__parameters:\n    a: 'unterminated\n",
    );
    assert!((3..=4).contains(&line), "line {line}: {text}");
}

#[test]
fn mixed_array_in_file_names_line_and_element() {
    let (_, line, text, reason, _) = file_error(
        "mixed.yaml",
        "/**:\n  ros__parameters:\n    ok: 1\n    cov: [0.05, 0, 0.1]\n",
    );
    assert_eq!(line, 4);
    assert_eq!(text, "0");
    assert!(reason.contains("mixes double and integer"), "{reason}");
}

#[test]
fn empty_value_and_empty_array_in_file() {
    let (_, line, _, reason, _) = file_error(
        "novalue.yaml",
        "/**:\n  ros__parameters:\n    a: 1\n    b:\n",
    );
    assert!(reason.contains("no value"), "{reason}");
    assert!((4..=5).contains(&line), "line {line}");
    let (_, line, text, reason, _) =
        file_error("emptyarr.yaml", "/**:\n  ros__parameters:\n    a: []\n");
    assert_eq!((line, text.as_str()), (3, "[]"));
    assert!(reason.contains("empty array"), "{reason}");
}

#[test]
fn structural_errors_in_files() {
    let (_, line, text, reason, _) = file_error("top.yaml", "ros__parameters:\n  a: 1\n");
    assert_eq!((line, text.as_str()), (1, "ros__parameters"));
    assert!(reason.contains("under a node name"), "{reason}");

    let (_, _, _, reason, _) = file_error("list.yaml", "- a\n- b\n");
    assert!(reason.contains("top level must be a mapping"), "{reason}");

    let (_, line, text, reason, _) = file_error(
        "scalar_node.yaml",
        "/**:\n  ros__parameters:\n    a: 1\ntalker: 3\n",
    );
    assert_eq!((line, text.as_str()), (4, "talker"));
    assert!(
        reason.contains("expected a mapping under node name"),
        "{reason}"
    );

    let (_, line, text, reason, _) =
        file_error("badkey.yaml", "/bad-name:\n  ros__parameters:\n    a: 1\n");
    assert_eq!(line, 2);
    assert_eq!(text, "/bad-name");
    assert!(reason.contains("character `-`"), "{reason}");

    let (_, _, _, reason, _) = file_error("params_scalar.yaml", "/**:\n  ros__parameters: 3\n");
    assert!(reason.contains("must hold a mapping"), "{reason}");

    let (_, line, _, reason, _) = file_error(
        "twodocs.yaml",
        "/**:\n  ros__parameters:\n    a: 1\n---\n/**:\n  ros__parameters:\n    a: 2\n",
    );
    assert!(reason.contains("more than one YAML document"), "{reason}");
    assert!(line >= 4, "line {line}");

    let (_, line, text, reason, _) = file_error(
        "alias.yaml",
        "/**:\n  ros__parameters:\n    a: &v 1\n    b: *v\n",
    );
    assert_eq!((line, text.as_str()), (4, "*alias"));
    assert!(reason.contains("aliases"), "{reason}");
}

#[test]
fn invalid_default_name_and_namespace() {
    assert!(matches!(
        parse_as(&[], "bad name", "/"),
        Err(ArgsError::InvalidNodeName { name, .. }) if name == "bad name"
    ));
    assert!(matches!(
        parse_as(&[], "", "/"),
        Err(ArgsError::InvalidNodeName { .. })
    ));
    assert!(matches!(
        parse_as(&[], "talker", "/a//b"),
        Err(ArgsError::InvalidNamespace { namespace, .. }) if namespace == "/a//b"
    ));
}

#[test]
fn errors_stop_at_the_first_malformed_argument() {
    // A malformed rule fails at once, even if unknown arguments came before it (as rcl).
    assert!(matches!(
        parse(&["--ros-args", "--foo", "-r", "nope"]),
        Err(ArgsError::InvalidRemapRule { .. })
    ));
}
