// Short labels for names on the map and in the Gantt chart: unique, and as short as they can be.
//
// A name is read as words and codes: `agv-01` is the word `agv` and the code `01`;
// `Place wall panel M001-W1` the words `Place wall panel` and the codes `M001`, `W1`. A
// label is a key of the words and the numbers of the codes (leading zeros dropped):
//
// * the key: each word's first letter (`a`, `PWP`; upper-cased when there are several
//   words), and more letters of every word for word sequences whose keys would meet
//   another sequence's (`agv` and `anchor` become `ag` and `an`, for the whole family);
// * the number: the last code's number if it tells the family's names apart (`ag1`,
//   `ag2`), else every code's number (`PWP1.1`, `PWP1.2`, `PWP2.1`);
// * names of at most 3 characters stay as they are; a label that would still meet another
//   (compared without case) is the full name, and a repeated full name gets `·2`.
//
// The full names are always shown beside the labels (titles, the map's key list).

const SEPARATORS = /[\s\-_/.,:;()#]+/;

function parts(name) {
  const tokens = String(name).split(SEPARATORS).filter(Boolean);
  const words = tokens.filter((t) => !/\d/.test(t)).map((t) => t.replace(/[^\p{L}]/gu, "")).filter(Boolean);
  const numbers = tokens.filter((t) => /\d/.test(t)).map((t) => String(Number((t.match(/\d+/g) || ["0"]).pop())));
  return {words, numbers};
}

function key(words, k) {
  const upper = words.length > 1;
  return words.map((w) => (upper ? w[0].toUpperCase() + w.slice(1, k) : w.slice(0, k))).join("");
}

/** Labels for `names` (aligned with them): unique without case, short (see the module comment). */
export function uniqueLabels(names) {
  const read = names.map((name) => ({name: String(name), ...parts(name)}));
  // 1. one key per word sequence, long enough to differ from every other sequence's key
  const sequences = new Map();  // sequence -> {words, k}
  for (const r of read) {
    r.sequence = r.words.join(" ").toLowerCase();
    if (!sequences.has(r.sequence)) sequences.set(r.sequence, {words: r.words, k: 1});
  }
  for (let round = 0; round < 50; round += 1) {
    const byKey = new Map();
    for (const [sequence, s] of sequences) {
      const id = key(s.words, s.k).toLowerCase();
      byKey.set(id, [...(byKey.get(id) || []), sequence]);
    }
    let grew = false;
    for (const group of byKey.values()) {
      if (group.length < 2) continue;
      for (const sequence of group) {
        const s = sequences.get(sequence);
        if (s.k < Math.max(1, ...s.words.map((w) => w.length))) { s.k += 1; grew = true; }
      }
    }
    if (!grew) break;
  }
  // 2. the number part: the last code if it separates the family, else all codes
  const families = new Map();
  for (const r of read) families.set(r.sequence, [...(families.get(r.sequence) || []), r]);
  for (const family of families.values()) {
    const last = family.map((r) => r.numbers[r.numbers.length - 1] || "");
    const enough = new Set(last).size === family.length;
    for (const r of family) {
      const s = sequences.get(r.sequence);
      r.label = r.name.length <= 3 ? r.name
        : key(s.words, s.k) + (enough ? (r.numbers[r.numbers.length - 1] || "") : r.numbers.join("."));
      if (!r.label) r.label = r.name;
    }
  }
  // 3. what still meets another label is the full name (then ·2, ·3 for repeated names)
  const count = new Map();
  for (const r of read) count.set(r.label.toLowerCase(), (count.get(r.label.toLowerCase()) || 0) + 1);
  const taken = new Set();
  return read.map((r) => {
    let label = count.get(r.label.toLowerCase()) > 1 ? r.name : r.label;
    for (let n = 2; taken.has(label.toLowerCase()); n += 1) label = `${r.name}·${n}`;
    taken.add(label.toLowerCase());
    return label;
  });
}
