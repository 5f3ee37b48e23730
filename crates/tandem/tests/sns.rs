//! `tandem sns` as a user runs it: a problem file in, a solution file out (format of `docs/sns.md`,
//! "Problem and solution files"); a malformed problem gets `bad_input` and the rest is solved; a
//! malformed file is an error naming the line.

use std::process::Command;

const PROBLEMS: &str = "sns_problems 1
# a 1-task acceleration problem that fits, one that must be scaled, one with a NaN
problem fits acc 3 1
lower -10 -10 -10
upper 10 10 10
task 1
J 1 1 0
dx 1
dJdq 0
end
problem scaled vel 2 1
lower -1 -1
upper 1 1
task 1
J 1 1
dx 4
end
problem broken acc 2 1
lower -1 -1
upper 1 1
task 1
J 1 nan
dx 1
dJdq 0
end
";

fn tandem(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tandem")).args(args).output().unwrap()
}

#[test]
fn solves_a_problem_file() {
    let dir = std::env::temp_dir().join(format!("tandem-sns-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = dir.join("problems.txt");
    let output = dir.join("solutions.txt");
    std::fs::write(&input, PROBLEMS).unwrap();
    let out =
        tandem(&["sns", "--input", input.to_str().unwrap(), "--output", output.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&output).unwrap();
    assert!(text.starts_with("sns_solutions 1"), "{text}");
    let solution = |id: &str| -> (String, Vec<f64>, Vec<f64>) {
        let block: Vec<&str> = text
            .split("\nend")
            .find(|b| b.contains(&format!("solution {id} ")))
            .unwrap_or_else(|| panic!("no solution {id} in\n{text}"))
            .lines()
            .collect();
        let head: Vec<&str> =
            block.iter().find(|l| l.starts_with("solution")).unwrap().split_whitespace().collect();
        let nums = |key: &str| -> Vec<f64> {
            block
                .iter()
                .find(|l| l.starts_with(key))
                .unwrap()
                .split_whitespace()
                .skip(1)
                .map(|x| x.parse().unwrap())
                .collect()
        };
        (head[3].to_string(), nums("dq"), nums("scales"))
    };
    // Fits: J dq = dx exactly, scale 1.
    let (status, dq, scales) = solution("fits");
    assert_eq!(status, "ok");
    // The minimum-norm command of J = [1 1 0], ẍ = 1 is [½ ½ 0].
    assert!((dq[0] + dq[1] - 1.0).abs() < 1e-12 && scales == [1.0]);
    assert!(dq.iter().zip([0.5, 0.5, 0.0]).all(|(a, b)| (a - b).abs() < 1e-12), "{dq:?}");
    // Scaled: |dq_i| ≤ 1 allows J dq = 2 at most: scale 0.5, direction kept.
    let (status, dq, scales) = solution("scaled");
    assert_eq!(status, "ok");
    assert!((scales[0] - 0.5).abs() < 1e-12 && (dq[0] + dq[1] - 2.0).abs() < 1e-12);
    // The only command reaching it inside the box: both joints at their bound.
    assert!(dq.iter().all(|v| (v - 1.0).abs() < 1e-12), "{dq:?}");
    // NaN: bad_input, the rest still solved.
    let (status, _, _) = solution("broken");
    assert_eq!(status, "bad_input");

    // A malformed file: the error names the line.
    std::fs::write(&input, "sns_problems 1\nproblem p acc 2 1\nlower -1 -1\nupper 1\n").unwrap();
    let out =
        tandem(&["sns", "--input", input.to_str().unwrap(), "--output", output.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("line"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
