//! Label edits: brush and eraser strokes, filled polygons and flood fill on a class-id map.

use deepgoal_core::label::{Class, LabelMap};

/// One edit of a frame's label, in image pixels.
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    /// Discs of `radius_px` along the polyline: intention, or (erase) intention back to free.
    Stroke {
        /// The stroke's points, image pixels.
        points: Vec<[f32; 2]>,
        /// Brush radius, pixels.
        radius_px: f32,
        /// Remove intention instead of painting it.
        erase: bool,
    },
    /// The inside of the polygon becomes intention.
    Polygon {
        /// Vertices, image pixels, in order.
        vertices: Vec<[f32; 2]>,
    },
    /// The 4-connected region of the clicked pixel's class becomes `class`.
    Fill {
        /// The clicked pixel.
        at: [u32; 2],
        /// The class to fill with.
        class: Class,
    },
}

impl Edit {
    /// Applies the edit to `map`.
    pub fn apply(&self, map: &mut LabelMap) {
        match self {
            Edit::Stroke { points, radius_px, erase } => stroke(map, points, *radius_px, *erase),
            Edit::Polygon { vertices } => polygon(map, vertices),
            Edit::Fill { at, class } => flood_fill(map, *at, *class),
        }
    }
}

fn stroke(map: &mut LabelMap, points: &[[f32; 2]], radius_px: f32, erase: bool) {
    let r = radius_px.max(0.5);
    let mut disc = |c: [f32; 2]| {
        let (u0, u1) = ((c[0] - r).floor().max(0.0) as u32, (c[0] + r).ceil().max(0.0) as u32);
        let (v0, v1) = ((c[1] - r).floor().max(0.0) as u32, (c[1] + r).ceil().max(0.0) as u32);
        for v in v0..=v1.min(map.height().saturating_sub(1)) {
            for u in u0..=u1.min(map.width().saturating_sub(1)) {
                let (du, dv) = (u as f32 + 0.5 - c[0], v as f32 + 0.5 - c[1]);
                if du * du + dv * dv > r * r {
                    continue;
                }
                if !erase {
                    map.set(u, v, Class::Intention);
                } else if map.class_at(u, v) == Some(Class::Intention) {
                    map.set(u, v, Class::Free);
                }
            }
        }
    };
    let Some(first) = points.first() else { return };
    disc(*first);
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        let steps = (length / (0.5 * r)).ceil().max(1.0) as usize;
        for k in 1..=steps {
            let t = k as f32 / steps as f32;
            disc([a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]);
        }
    }
}

/// Pixels whose centre is inside the polygon (even-odd rule) become intention.
fn polygon(map: &mut LabelMap, vertices: &[[f32; 2]]) {
    if vertices.len() < 3 {
        return;
    }
    let v_min = vertices.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min).floor().max(0.0) as u32;
    let v_max = vertices.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max).ceil().max(0.0) as u32;
    for v in v_min..=v_max.min(map.height().saturating_sub(1)) {
        let y = v as f32 + 0.5;
        // Crossings of the row with the polygon's edges, then fill between pairs.
        let mut xs: Vec<f32> = Vec::new();
        for k in 0..vertices.len() {
            let (a, b) = (vertices[k], vertices[(k + 1) % vertices.len()]);
            if (a[1] <= y) != (b[1] <= y) {
                xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
            }
        }
        xs.sort_by(f32::total_cmp);
        for pair in xs.chunks_exact(2) {
            let u0 = (pair[0] - 0.5).ceil().max(0.0) as u32;
            let u1 = (pair[1] - 0.5).floor();
            if u1 < 0.0 {
                continue;
            }
            for u in u0..=(u1 as u32).min(map.width().saturating_sub(1)) {
                map.set(u, v, Class::Intention);
            }
        }
    }
}

fn flood_fill(map: &mut LabelMap, at: [u32; 2], class: Class) {
    let Some(from) = map.class_at(at[0], at[1]) else { return };
    if from == class {
        return;
    }
    let mut stack = vec![(at[0], at[1])];
    while let Some((u, v)) = stack.pop() {
        if map.class_at(u, v) != Some(from) {
            continue;
        }
        map.set(u, v, class);
        if u > 0 {
            stack.push((u - 1, v));
        }
        if v > 0 {
            stack.push((u, v - 1));
        }
        stack.push((u + 1, v));
        stack.push((u, v + 1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stroke_paints_a_capsule_and_the_eraser_only_removes_intention() {
        let mut map = LabelMap::filled(40, 20, Class::Free);
        map.set(35, 10, Class::Obstacle);
        Edit::Stroke { points: vec![[5.0, 10.0], [30.0, 10.0]], radius_px: 3.0, erase: false }.apply(&mut map);
        assert_eq!(map.class_at(5, 10), Some(Class::Intention));
        assert_eq!(map.class_at(17, 12), Some(Class::Intention), "inside the capsule");
        assert_eq!(map.class_at(17, 15), Some(Class::Free), "outside its radius");
        let painted = map.count(Class::Intention);
        // A 25 px long, 6 px wide capsule: about 25·6 + π·9 pixels.
        assert!((150..=200).contains(&painted), "{painted}");
        Edit::Stroke { points: vec![[30.0, 10.0], [38.0, 10.0]], radius_px: 3.0, erase: true }.apply(&mut map);
        assert_eq!(map.class_at(31, 10), Some(Class::Free));
        assert_eq!(map.class_at(35, 10), Some(Class::Obstacle), "the eraser leaves other classes");
    }

    #[test]
    fn a_polygon_fills_its_inside_exactly() {
        let mut map = LabelMap::filled(20, 20, Class::Free);
        Edit::Polygon { vertices: vec![[2.0, 2.0], [12.0, 2.0], [12.0, 7.0], [2.0, 7.0]] }.apply(&mut map);
        // Pixel centres 2.5…11.5 × 2.5…6.5: 10 × 5.
        assert_eq!(map.count(Class::Intention), 50);
        assert_eq!(map.class_at(2, 2), Some(Class::Intention));
        assert_eq!(map.class_at(12, 2), Some(Class::Free));
        // A triangle covers about half its box.
        let mut map = LabelMap::filled(20, 20, Class::Free);
        Edit::Polygon { vertices: vec![[0.0, 0.0], [20.0, 0.0], [0.0, 20.0]] }.apply(&mut map);
        assert!((180..=220).contains(&map.count(Class::Intention)), "{}", map.count(Class::Intention));
    }

    #[test]
    fn fill_stops_at_other_classes() {
        let mut map = LabelMap::filled(10, 10, Class::Free);
        for v in 0..10 {
            map.set(5, v, Class::Obstacle);
        }
        Edit::Fill { at: [1, 1], class: Class::Intention }.apply(&mut map);
        assert_eq!(map.count(Class::Intention), 50);
        assert_eq!(map.class_at(7, 3), Some(Class::Free));
    }
}
