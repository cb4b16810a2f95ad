//! Linux's CPU lists (`0-3,8-11`): what sysfs, cgroups and `/proc/self/status` write, and what
//! `collide topology` prints back.

/// Highest CPU id a list may name: Linux's `NR_CPUS` tops out at 8192; anything past it is a
/// corrupt file, not a machine.
pub const MAX_CPU_ID: usize = 8191;

/// The CPUs of a list such as `0-3,8,10-11`, in increasing order without repeats; an empty
/// list (a blank file: no CPUs) is valid. Refused with the reason: an empty item (`0-3,,5`), a
/// range that runs backwards (`7-2`), a number that is not one, or an id past [`MAX_CPU_ID`].
pub fn parse(text: &str) -> Result<Vec<usize>, String> {
    let text = text.trim();
    let mut cpus = Vec::new();
    if text.is_empty() {
        return Ok(cpus);
    }
    let id = |s: &str| -> Result<usize, String> {
        let s = s.trim();
        if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(format!("'{s}' is not a CPU id"));
        }
        match s.parse::<usize>() {
            Ok(n) if n <= MAX_CPU_ID => Ok(n),
            _ => Err(format!(
                "CPU id {s} is past the largest Linux allows ({MAX_CPU_ID})"
            )),
        }
    };
    for item in text.split(',') {
        if item.trim().is_empty() {
            return Err(format!(
                "'{text}' has an empty item (two commas, or one at an end)"
            ));
        }
        match item.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (id(a)?, id(b)?);
                if b < a {
                    return Err(format!("the range '{}' runs backwards", item.trim()));
                }
                cpus.extend(a..=b);
            }
            None => cpus.push(id(item)?),
        }
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

/// A sorted list of CPUs as Linux writes it: runs of two or more as ranges (`0-3,8,10-11`),
/// `-` for none.
pub fn format(cpus: &[usize]) -> String {
    if cpus.is_empty() {
        return "-".into();
    }
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < cpus.len() {
        let mut j = i;
        while j + 1 < cpus.len() && cpus[j + 1] == cpus[j] + 1 {
            j += 1;
        }
        if i == j {
            out.push(cpus[i].to_string());
        } else {
            out.push(format!("{}-{}", cpus[i], cpus[j]));
        }
        i = j + 1;
    }
    out.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_linux_writes() {
        assert_eq!(parse("0-3,8-11\n").unwrap(), vec![0, 1, 2, 3, 8, 9, 10, 11]);
        assert_eq!(parse("5").unwrap(), vec![5]);
        assert_eq!(parse("\n").unwrap(), Vec::<usize>::new());
        assert_eq!(parse("3,1-2").unwrap(), vec![1, 2, 3]);
    }

    #[test]
    fn refuses_what_linux_never_writes() {
        for (bad, why) in [
            ("0-3,,5", "empty item"),
            (",1", "empty item"),
            ("7-2", "backwards"),
            ("a-3", "not a CPU id"),
            ("-1", "not a CPU id"),
            ("1-", "not a CPU id"),
            ("99999999999999999999", "past the largest"),
            ("9000", "past the largest"),
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn writes_back_as_linux_does() {
        assert_eq!(format(&[0, 1, 2, 3, 8, 9, 10, 11]), "0-3,8-11");
        assert_eq!(format(&[0, 2, 4]), "0,2,4");
        assert_eq!(format(&[0, 1, 5]), "0-1,5");
        assert_eq!(format(&[]), "-");
        for list in ["0-3,8-11", "7", "0,2-9,12"] {
            assert_eq!(format(&parse(list).unwrap()), list);
        }
    }
}
