-- Token lifecycle (issue 13): tokens expire. NULL = never (tokens minted
-- before expiry existed); new tokens always get an expire_time from the gateway.
ALTER TABLE api_tokens ADD COLUMN expire_time timestamptz;
