// Starts Swagger UI on /docs. A file rather than FastAPI's inline script, so the page runs under the
// app's Content-Security-Policy (no inline script); the OpenAPI URL comes from the page, which adds
// the root path the app is served under.
const container = document.getElementById("swagger-ui");
window.ui = SwaggerUIBundle({
  url: container.dataset.openapiUrl,
  dom_id: "#swagger-ui",
  layout: "BaseLayout",
  deepLinking: true,
  showExtensions: true,
  showCommonExtensions: true,
  validatorUrl: null, // no call to swagger.io's online validator
  presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
});
