//! Every malformed-URDF case gives its own `UrdfError` variant, naming the element.

use tgmp_core::robot::{RobotModel, UrdfError};

fn robot(body: &str) -> String {
    format!(r#"<robot name="r">{body}</robot>"#)
}

fn joint(name: &str, kind: &str, parent: &str, child: &str, extra: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>{extra}</joint>"#
    )
}

const LIMIT: &str = r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#;

fn error(text: &str) -> UrdfError {
    RobotModel::from_urdf_str(text).expect_err("the URDF should be rejected")
}

#[test]
fn unparsable_text() {
    assert!(matches!(
        error("<robot><link name='a'>"),
        UrdfError::Parse { .. }
    ));
    assert!(matches!(error("not xml at all"), UrdfError::Parse { .. }));
}

#[test]
fn unknown_joint_type() {
    let text = robot(&format!(
        "<link name='a'/><link name='b'/>{}",
        joint("j1", "ball", "a", "b", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::UnknownJointType {
            joint: "j1".into(),
            joint_type: "ball".into()
        }
    );
}

#[test]
fn unsupported_joint_type() {
    let text = robot(&format!(
        "<link name='a'/><link name='b'/>{}",
        joint("free", "floating", "a", "b", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::UnsupportedJointType {
            joint: "free".into(),
            joint_type: "floating".into()
        }
    );
}

#[test]
fn missing_parent_and_child_elements() {
    let text = robot(
        "<link name='a'/><link name='b'/><joint name='j' type='fixed'><child link='b'/></joint>",
    );
    assert_eq!(error(&text), UrdfError::MissingParent { joint: "j".into() });
    let text = robot(
        "<link name='a'/><link name='b'/><joint name='k' type='fixed'><parent link='a'/></joint>",
    );
    assert_eq!(error(&text), UrdfError::MissingChild { joint: "k".into() });
}

#[test]
fn unknown_links() {
    let text = robot(&format!(
        "<link name='a'/>{}",
        joint("j", "fixed", "ghost", "a", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::UnknownLink {
            joint: "j".into(),
            role: "parent",
            link: "ghost".into()
        }
    );
    let text = robot(&format!(
        "<link name='a'/>{}",
        joint("j", "fixed", "a", "ghost", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::UnknownLink {
            joint: "j".into(),
            role: "child",
            link: "ghost".into()
        }
    );
}

#[test]
fn no_links_and_duplicates() {
    assert_eq!(error("<robot name='r'></robot>"), UrdfError::NoLinks);
    assert_eq!(
        error(&robot("<link name='a'/><link name='a'/>")),
        UrdfError::DuplicateLink { link: "a".into() }
    );
    let text = robot(&format!(
        "<link name='a'/><link name='b'/><link name='c'/>{}{}",
        joint("j", "fixed", "a", "b", ""),
        joint("j", "fixed", "a", "c", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::DuplicateJoint { joint: "j".into() }
    );
}

#[test]
fn two_parents() {
    let text = robot(&format!(
        "<link name='a'/><link name='b'/><link name='c'/>{}{}{}",
        joint("ab", "fixed", "a", "b", ""),
        joint("ac", "fixed", "a", "c", ""),
        joint("cb", "fixed", "c", "b", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::MultipleParents {
            link: "b".into(),
            first: "ab".into(),
            second: "cb".into()
        }
    );
}

#[test]
fn two_roots() {
    let text = robot(&format!(
        "<link name='a'/><link name='b'/><link name='island'/>{}",
        joint("ab", "fixed", "a", "b", "")
    ));
    assert_eq!(
        error(&text),
        UrdfError::MultipleRoots {
            first: "a".into(),
            second: "island".into()
        }
    );
}

#[test]
fn cycles() {
    // Every link has a parent: no root at all.
    let text = robot(&format!(
        "<link name='a'/><link name='b'/>{}{}",
        joint("ab", "fixed", "a", "b", ""),
        joint("ba", "fixed", "b", "a", "")
    ));
    assert!(matches!(error(&text), UrdfError::Cycle { .. }));
    // A root plus a detached loop b -> c -> b.
    let text = robot(&format!(
        "<link name='a'/><link name='b'/><link name='c'/>{}{}",
        joint("bc", "fixed", "b", "c", ""),
        joint("cb", "fixed", "c", "b", "")
    ));
    assert_eq!(error(&text), UrdfError::Cycle { link: "b".into() });
}

#[test]
fn non_finite_numbers() {
    for (extra, element) in [
        (r#"<origin xyz="0 NaN 0"/>"#, "joint 'j' origin xyz"),
        (
            r#"<origin xyz="0 0 0" rpy="inf 0 0"/>"#,
            "joint 'j' origin rpy",
        ),
        (r#"<axis xyz="0 nan 1"/>"#, "joint 'j' axis xyz"),
    ] {
        let text = robot(&format!(
            "<link name='a'/><link name='b'/>{}",
            joint("j", "revolute", "a", "b", &format!("{extra}{LIMIT}"))
        ));
        match error(&text) {
            UrdfError::NonFinite {
                element: got,
                value,
            } => {
                assert_eq!(got, element);
                assert!(!value.is_finite());
            }
            other => panic!("{extra}: {other:?}"),
        }
    }
    let text = robot(&format!(
        "<link name='a'/><link name='b'/>{}",
        joint(
            "j",
            "revolute",
            "a",
            "b",
            r#"<limit lower="-1" upper="1" effort="NaN" velocity="1"/>"#
        )
    ));
    assert!(matches!(
        error(&text),
        UrdfError::NonFinite { element, .. } if element == "joint 'j' limit effort"
    ));
}

#[test]
fn zero_axis() {
    let text = robot(&format!(
        "<link name='a'/><link name='b'/>{}",
        joint(
            "j",
            "prismatic",
            "a",
            "b",
            &format!(r#"<axis xyz="0 0 0"/>{LIMIT}"#)
        )
    ));
    assert_eq!(error(&text), UrdfError::ZeroAxis { joint: "j".into() });
}

#[test]
fn inverted_limits() {
    let text = robot(&format!(
        "<link name='a'/><link name='b'/>{}",
        joint(
            "j",
            "revolute",
            "a",
            "b",
            r#"<limit lower="1" upper="-1" effort="1" velocity="1"/>"#
        )
    ));
    assert_eq!(
        error(&text),
        UrdfError::InvertedLimits {
            joint: "j".into(),
            lower: 1.0,
            upper: -1.0
        }
    );
}

#[test]
fn messages_name_the_element() {
    let text = robot(&format!(
        "<link name='a'/>{}",
        joint("hip", "fixed", "a", "thigh", "")
    ));
    let message = error(&text).to_string();
    assert!(
        message.contains("hip") && message.contains("thigh"),
        "{message}"
    );
}
