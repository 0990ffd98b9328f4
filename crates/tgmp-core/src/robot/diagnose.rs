//! Names the joint behind a urdf-rs parse failure.
//!
//! urdf-rs reports some structural mistakes (an unknown joint type, a joint without `<parent>`)
//! as a generic deserialisation message that does not say which joint is wrong. When urdf-rs
//! fails, this module scans the `<joint>` start tags of the text for those mistakes so that the
//! error can name the element. It only refines a failure urdf-rs has already reported; anything
//! it does not recognise stays a [`UrdfError::Parse`].

use super::error::UrdfError;

/// The joint types of the URDF specification.
const URDF_JOINT_TYPES: [&str; 7] = [
    "revolute",
    "continuous",
    "prismatic",
    "fixed",
    "floating",
    "planar",
    "spherical",
];

/// The most specific error for a text that urdf-rs rejected with `message`.
pub(super) fn explain_parse_failure(text: &str, message: String) -> UrdfError {
    let text = strip_comments(text);
    for joint in joint_elements(&text) {
        let Some(joint_type) = joint.attribute("type") else {
            // `<joint>` without a type is a transmission's reference, not a kinematic joint.
            continue;
        };
        let name = joint.attribute("name").unwrap_or_default().to_owned();
        if !URDF_JOINT_TYPES.contains(&joint_type) {
            return UrdfError::UnknownJointType {
                joint: name,
                joint_type: joint_type.to_owned(),
            };
        }
        if !has_child_element(joint.body, "parent") {
            return UrdfError::MissingParent { joint: name };
        }
        if !has_child_element(joint.body, "child") {
            return UrdfError::MissingChild { joint: name };
        }
    }
    UrdfError::Parse { message }
}

/// A `<joint ...>` element: its start tag's attribute text and its body (empty if self-closing).
struct JointElement<'a> {
    attributes: &'a str,
    body: &'a str,
}

impl<'a> JointElement<'a> {
    /// The value of attribute `key`, quoted with `"` or `'`.
    fn attribute(&self, key: &str) -> Option<&'a str> {
        let mut rest = self.attributes;
        while let Some(pos) = rest.find(key) {
            let before_ok = pos == 0
                || rest[..pos]
                    .chars()
                    .next_back()
                    .is_some_and(char::is_whitespace);
            let after = rest[pos + key.len()..].trim_start();
            if before_ok && let Some(after_eq) = after.strip_prefix('=') {
                let after_eq = after_eq.trim_start();
                let quote = after_eq.chars().next()?;
                if quote == '"' || quote == '\'' {
                    let value = &after_eq[1..];
                    return value.find(quote).map(|end| &value[..end]);
                }
            }
            rest = &rest[pos + key.len()..];
        }
        None
    }
}

/// Every `<joint` element in document order.
fn joint_elements(text: &str) -> Vec<JointElement<'_>> {
    let mut joints = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find("<joint") {
        let after_name = &rest[start + "<joint".len()..];
        if !after_name.starts_with(|c: char| c.is_whitespace() || c == '>' || c == '/') {
            rest = after_name;
            continue;
        }
        let Some(tag_end) = after_name.find('>') else {
            break;
        };
        let tag = &after_name[..tag_end];
        let after_tag = &after_name[tag_end + 1..];
        if let Some(attributes) = tag.strip_suffix('/') {
            joints.push(JointElement {
                attributes,
                body: "",
            });
            rest = after_tag;
        } else {
            let body_end = after_tag.find("</joint").unwrap_or(after_tag.len());
            joints.push(JointElement {
                attributes: tag,
                body: &after_tag[..body_end],
            });
            rest = &after_tag[body_end..];
        }
    }
    joints
}

/// Whether `body` holds an element `<name ...>` or `<name/>`.
fn has_child_element(body: &str, name: &str) -> bool {
    let tag = format!("<{name}");
    body.match_indices(&tag).any(|(pos, _)| {
        body[pos + tag.len()..].starts_with(|c: char| c.is_whitespace() || c == '>' || c == '/')
    })
}

/// The text with every `<!-- ... -->` comment removed.
fn strip_comments(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(start) = rest.find("<!--") {
        out.push_str(&rest[..start]);
        match rest[start..].find("-->") {
            Some(end) => rest = &rest[start + end + 3..],
            None => return out,
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_quoted_attributes() {
        let text = r#"<robot><joint  type='ball' name="j1"><parent link="a"/></joint></robot>"#;
        let joints = joint_elements(text);
        assert_eq!(joints.len(), 1);
        assert_eq!(joints[0].attribute("name"), Some("j1"));
        assert_eq!(joints[0].attribute("type"), Some("ball"));
        assert!(has_child_element(joints[0].body, "parent"));
        assert!(!has_child_element(joints[0].body, "child"));
    }

    #[test]
    fn ignores_commented_joints_and_other_tags() {
        let text = "<robot><!-- <joint name='x' type='bad'/> --><jointx/><joint name='j' type='fixed'>\
                    <parent link='a'/><child link='b'/></joint></robot>";
        let err = explain_parse_failure(text, "urdf-rs said no".to_owned());
        assert_eq!(
            err,
            UrdfError::Parse {
                message: "urdf-rs said no".to_owned()
            }
        );
    }

    #[test]
    fn names_a_joint_without_child() {
        let text = "<robot><joint name='j' type='fixed'><parent link='a'/></joint></robot>";
        let err = explain_parse_failure(text, String::new());
        assert_eq!(
            err,
            UrdfError::MissingChild {
                joint: "j".to_owned()
            }
        );
    }
}
