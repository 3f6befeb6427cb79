# buf lint configuration for the sim.v1 API.
# The API follows Google's AIP resource-oriented design: Get/Create/Update return
# the resource itself (AIP-131/133/134), so buf's STANDARD response-naming rules
# that require a `<Rpc>Response` wrapper for every method are turned off.
version: v2
modules:
  - path: .
lint:
  use:
    - STANDARD
  except:
    - RPC_RESPONSE_STANDARD_NAME
    - RPC_REQUEST_RESPONSE_UNIQUE
breaking:
  use:
    - FILE
