// MathJax 2.7 configuration, read by mathjax/MathJax.js (served with the site: no network).
// Formulas come from pymdownx.arithmatex as <script type="math/tex"> elements.
window.MathJax = {
  jax: ["input/TeX", "output/HTML-CSS"],
  extensions: ["MathMenu.js", "MathZoom.js"],
  TeX: { extensions: ["AMSmath.js", "AMSsymbols.js", "noErrors.js", "noUndefined.js"],
         equationNumbers: { autoNumber: "none" } },
  "HTML-CSS": { availableFonts: ["STIX-Web"], preferredFont: "STIX-Web", webFont: "STIX-Web",
                imageFont: null },
  showProcessingMessages: false,
  messageStyle: "none"
};
